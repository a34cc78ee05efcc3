"""Reporting: statistics, the report's sections and rendering, the paper's figures, the section-4 analyses."""
