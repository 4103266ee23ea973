from sb3_trustcomm.common.aux import AUX_COEFS, AuxLossMixin, CommMetricsCallback

__all__ = ["AUX_COEFS", "AuxLossMixin", "CommMetricsCallback"]
