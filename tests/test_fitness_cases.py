"""Edge cases of the fitness reconstruction that the mutation run of ``qdsega_torch/ga/fitness.py``
found untested: which values count as penalties, dtypes, n = 0, and validation."""

import pytest
import torch

from qdsega_torch.ga.fitness import FitnessConfig, qdsega_fitness


def test_only_negative_q_values_are_scaled_by_p():
    # 0.5 and 0 are rewards (kept as they are), -0.5 a penalty (times p)
    q = torch.tensor([[0.5], [0.0], [-0.5]])
    cfg = FitnessConfig(k_f=0.0, p=0.1, full_weights=(1.0, 10.0, 100.0))
    assert torch.allclose(qdsega_fitness(q, torch.zeros(1), cfg), torch.tensor([0.5 + 0.0 - 5.0]))


def test_float64_table_is_computed_in_float64():
    # 0.6 and 0.4 in float32 would be off by ~1e-8 relative: the weights follow the table's dtype
    q = torch.tensor([[10.0, 1 / 3], [-1.0, 3.0]], dtype=torch.float64)
    usage = torch.tensor([0.25, 0.0], dtype=torch.float64)
    got = qdsega_fitness(q, usage)
    assert got.dtype == torch.float64
    want = torch.tensor([0.6 * 10.0 + 0.4 * -0.1 + 200 * 0.25, 0.6 * 3.0 + 0.4 * (1 / 3)], dtype=torch.float64)
    assert torch.equal(got, want)


def test_integer_table_is_promoted_to_float():
    q = torch.tensor([[10, -20], [-5, 5]])
    usage = torch.tensor([0.5, 0.25])
    got = qdsega_fitness(q, usage)
    assert got.dtype == torch.float32
    assert torch.allclose(got, qdsega_fitness(q.float(), usage))


def test_fitness_has_the_tables_dtype_whatever_the_usage_dtype():
    q = torch.tensor([[1.0, 2.0]])
    assert qdsega_fitness(q, torch.tensor([0.5, 0.5], dtype=torch.float64)).dtype == torch.float32
    assert qdsega_fitness(q, [0.5, 0.5]).dtype == torch.float32


def test_weights_follow_the_requested_dtype():
    assert FitnessConfig().weights(3, dtype=torch.float64).dtype == torch.float64
    assert FitnessConfig(full_weights=(0.5, 0.5)).weights(2, dtype=torch.float64).dtype == torch.float64


def test_weights_for_no_state_and_one_state():
    assert FitnessConfig().weights(0).shape == (0,)
    assert torch.allclose(FitnessConfig(w_first=0.6, w_last=0.4).weights(1), torch.tensor([1.0]))
    assert torch.allclose(FitnessConfig().weights(3), torch.tensor([0.6, 0.0, 0.4]))


@pytest.mark.parametrize("bad", [True, "1", None, float("nan")])
@pytest.mark.parametrize("name", ["k_f", "p", "w_first", "w_last"])
def test_validate_rejects_non_numbers_by_name(name, bad):
    with pytest.raises(ValueError, match=rf"FitnessConfig\.{name} must be a real number"):
        FitnessConfig(**{name: bad}).validate()


def test_usage_shape_error_names_the_number_of_actions():
    q = torch.zeros(2, 4, 3)  # [B, n_states, n_actions]
    with pytest.raises(ValueError, match=r"\[\.\.\., 3\], got shape \(2, 4\)"):
        qdsega_fitness(q, torch.zeros(2, 4))
