"""Perception: the object's points out of a raw camera cloud (segment); no tie to the servo."""
