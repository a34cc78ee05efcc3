"""`batbot bench` (`make bench`): speed is measured here, never in timed tests."""
