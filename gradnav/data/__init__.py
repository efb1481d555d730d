"""Package data: the DBC file that defines every CAN frame."""
