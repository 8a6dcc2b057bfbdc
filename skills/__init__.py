"""skills: non-blocking robot skills on the HAL (approach, extract, stabilise, release, retreat).

May import hal and sim. (Empty so far.)
"""
