"""batbot.cli: the thin Typer app."""
