"""Drivers: what turns the world into dialogue events and carries out the dialogue's actions.

`live` drives a stop-and-go demonstration from a capture source (a camera, a Kinect, or a
recording replayed as one). Drivers sit above dialogue and below the command line; nothing
below them imports them. Importing this package imports no driver.
"""
