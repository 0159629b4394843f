"""Widgets of the ITES app: frame preview, motion meter, conversation log, segment table."""
