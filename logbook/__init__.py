"""logbook: the MCAP recorder and reader, shift review, and the replay HAL backend.

May import hal and sim. (Empty so far.)
"""
