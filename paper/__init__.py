"""The manuscript: ``paper/manuscript.md`` filled from the analyses' outputs by ``paper.build``."""
