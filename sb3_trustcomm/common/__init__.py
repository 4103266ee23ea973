from sb3_trustcomm.common.aux import AUX_TERMS, AuxLossMixin, CommStatsCallback

__all__ = ["AUX_TERMS", "AuxLossMixin", "CommStatsCallback"]
