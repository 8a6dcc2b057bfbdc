"""interaction: intents, referring expressions, clarification, offline LLM and speech.

Knows scenes and words, not motors. May import hal and sim. (Empty so far.)
"""
