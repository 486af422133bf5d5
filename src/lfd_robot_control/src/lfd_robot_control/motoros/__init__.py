"""Yaskawa Motoman with MotoROS: its message types and layouts (`message`) and the client
back-end (`client`)."""
