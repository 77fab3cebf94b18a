"""scikit-learn estimator checks for drake_tactile.lwpr.LWPR (sklearn: test-only dep)."""
import pytest

sk_checks = pytest.importorskip("sklearn.utils.estimator_checks")

from drake_tactile.lwpr import LWPR  # noqa: E402

# Checks that are expected to fail, each with its reason.
EXPECTED_FAILED = {
    "check_fit2d_predict1d": (
        "by the project's API contract predict() accepts ONE sample as a 1-D array "
        "of length n_features (the 1 kHz control loop's call), so a 1-D X does not "
        "raise"),
}


def _expected_failed(estimator):
    return EXPECTED_FAILED


@sk_checks.parametrize_with_checks([LWPR(random_state=0)],
                                   expected_failed_checks=_expected_failed)
def test_sklearn_compatible(estimator, check):
    check(estimator)
