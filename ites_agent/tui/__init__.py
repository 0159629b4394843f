"""The Textual app: teaching, review and task screens driving the dialogue manager."""
