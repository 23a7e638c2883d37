import numpy as np
import pytest
import torch
from sklearn.gaussian_process.kernels import RBF

from lgp_minimal.kernels import rbf

torch.manual_seed(0)


def random_case(E=3, N=7, M=5, D=4):
    x1 = torch.randn(N, D, dtype=torch.float64)
    x2 = torch.randn(M, D, dtype=torch.float64)
    lengthscale = torch.rand(E, D, dtype=torch.float64) + 0.3
    outputscale = torch.rand(E, dtype=torch.float64) + 0.5
    return x1, x2, lengthscale, outputscale


def test_matches_sklearn_ard_rbf():
    x1, x2, ls, os_ = random_case()
    K = rbf(x1, x2, ls, os_)
    assert K.shape == (3, 7, 5)
    for e in range(3):
        ref = os_[e].item() * RBF(ls[e].numpy())(x1.numpy(), x2.numpy())
        np.testing.assert_allclose(K[e].numpy(), ref, rtol=1e-12, atol=1e-14)


def test_invariants_symmetry_self_and_diagonal():
    x1, _, ls, os_ = random_case()
    K = rbf(x1, x1, ls, os_)
    torch.testing.assert_close(K, K.mT, rtol=1e-14, atol=1e-15)
    torch.testing.assert_close(K, rbf(x1, x1.clone(), ls, os_), rtol=1e-12, atol=1e-14)
    torch.testing.assert_close(K.diagonal(dim1=-2, dim2=-1), os_[:, None].expand(3, 7),
                               rtol=0, atol=0)
    assert bool((torch.linalg.eigvalsh(K) > -1e-12).all())


def test_equation_3_3_4_is_the_unit_case():
    x = torch.linspace(0, 3, 4, dtype=torch.float64)[:, None]
    K = rbf(x, x, 1.0, 1.0)
    torch.testing.assert_close(K, torch.exp(-0.5 * (x - x.T) ** 2))


def test_gradcheck():
    x1, x2, ls, os_ = random_case(E=2, N=4, M=3, D=2)
    args = [t.clone().requires_grad_() for t in (x1, x2, ls, os_)]
    assert torch.autograd.gradcheck(rbf, args)
    assert torch.autograd.gradcheck(lambda a, l, s: rbf(a, a, l, s), [args[0], args[2], args[3]])


@pytest.mark.parametrize("bad, match", [
    (dict(x2=torch.randn(5, 3, dtype=torch.float64)), "input dimensions"),
    (dict(lengthscale=torch.ones(3, 3, dtype=torch.float64)), "lengthscale must be"),
    (dict(lengthscale=-torch.ones(3, 4, dtype=torch.float64)), "lengthscale must be positive"),
    (dict(outputscale=torch.zeros(3, dtype=torch.float64)), "outputscale"),
    (dict(x1=torch.randn(7, dtype=torch.float64)), r"\(\.\.\., N, D\)"),
])
def test_bad_input(bad, match):
    x1, x2, ls, os_ = random_case()
    kw = dict(x1=x1, x2=x2, lengthscale=ls, outputscale=os_) | bad
    with pytest.raises(ValueError, match=match):
        rbf(**kw)
