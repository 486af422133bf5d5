"""ABB IRC5 with abb_driver's RAPID server: the client back-end (`client`) on simple_message."""
