"""Files: recordings, motion clips and their format, USD export, previews, match summaries, atomic writes."""
