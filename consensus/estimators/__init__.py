"""The distributed estimators of G_hat (Remark 1): dac, flow, accelerated, finite_time."""
