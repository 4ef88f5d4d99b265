"""Symbolic core: the household domain, symbolic state, Construct, Fast Downward solving and the verifier."""
