"""KUKA KRC4 through RSI (the Robot Sensor Interface) as kuka_rsi_hw_interface speaks it: the
XML datagrams (`message`) and the client back-end (`client`) that answers every cycle."""
