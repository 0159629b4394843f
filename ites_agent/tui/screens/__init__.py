"""Screens of the ITES app: teaching, review, the task model, and small modals."""
