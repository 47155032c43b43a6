"""The ground station's data link to the Arduino: the messages (defined once, ``messages``), their
frames (COBS-framed, CRC-16/MCRF4XX checked, ``codec``) and a ``Link`` over a serial port (``port``)."""
