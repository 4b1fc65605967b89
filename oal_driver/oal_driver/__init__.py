"""oal_driver: Dynamixel AX-12A driver node, Protocol 1.0 codec and the mock bus."""
