import pytest
import torch

from lgp_minimal.linalg import NotPositiveDefiniteError, safe_cholesky, sample_mvn


def test_safe_cholesky_matches_torch_on_spd():
    A = torch.randn(3, 6, 6, dtype=torch.float64)
    A = A @ A.mT + 6 * torch.eye(6, dtype=torch.float64)
    torch.testing.assert_close(safe_cholesky(A), torch.linalg.cholesky(A), rtol=0, atol=0)


def test_jitter_only_on_failed_entries_and_warns():
    good = torch.eye(4, dtype=torch.float64)
    v = torch.ones(4, 1, dtype=torch.float64)
    singular = v @ v.mT                                     # rank one
    with pytest.warns(RuntimeWarning, match="jitter"):
        L = safe_cholesky(torch.stack([good, singular]))
    torch.testing.assert_close(L[0], good, rtol=0, atol=0)  # untouched
    assert torch.allclose(L[1] @ L[1].mT, singular, atol=1e-5)


def test_indefinite_matrix_raises_with_names_and_hint():
    A = torch.diag(torch.tensor([1.0, -1.0], dtype=torch.float64))
    with pytest.raises(NotPositiveDefiniteError, match=r"GP output 0.*raise the bound"):
        safe_cholesky(A[None], names=["GP output 0"], hint="raise the bound")


def test_nan_matrix_raises_clearly():
    A = torch.eye(3, dtype=torch.float64)
    A[1, 0] = A[0, 1] = float("nan")
    with pytest.raises(NotPositiveDefiniteError, match="NaN"):
        safe_cholesky(A)


def test_sample_mvn_moments():
    g = torch.Generator().manual_seed(0)
    mean = torch.tensor([1.0, -2.0], dtype=torch.float64)
    cov = torch.tensor([[2.0, 0.6], [0.6, 0.5]], dtype=torch.float64)
    s = sample_mvn(mean, cov, 200_000, generator=g)
    assert s.shape == (200_000, 2)
    torch.testing.assert_close(s.mean(0), mean, atol=0.01, rtol=0)
    torch.testing.assert_close(torch.cov(s.T), cov, atol=0.03, rtol=0)  # ~5 standard errors
    with pytest.raises(ValueError, match="do not match"):
        sample_mvn(mean, cov[:1], 3)
