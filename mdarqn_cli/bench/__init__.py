"""`mdarqn bench`: the tool's speed measured against this machine's own limits (issue 6)."""
