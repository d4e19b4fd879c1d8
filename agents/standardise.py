"""Where model zips saved before agents/ was split find the BC policies' features extractor.

SB3 pickles the extractor class by its module path; zips written before the split name
``agents.standardise.StandardisedExtractor``. The class lives in
:mod:`agents.policies.standardise`.
"""

from agents.policies.standardise import StandardisedExtractor

__all__ = ["StandardisedExtractor"]
