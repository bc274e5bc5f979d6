"""Perception: the object's points out of a raw camera cloud (segment); no tie to the servo."""

from .segment import SegmentParams, Segmentation, segment

__all__ = ["SegmentParams", "Segmentation", "segment"]
