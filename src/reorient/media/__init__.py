"""Media: the report, video, viewer and export of a plan."""
