"""Evaluation of paper section VI: test sets with oracle labels, Table I metrics, live handshake trials."""
