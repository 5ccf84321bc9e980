"""Files: recordings, USD export, contact-sheet previews, match summaries, atomic writes."""
