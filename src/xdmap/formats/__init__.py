"""The label formats of the ecosystem: SemanticKITTI (points) and COCO panoptic (images)."""
