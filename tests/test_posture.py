import pytest
import torch

from envs.posture import (
    bits_to_genes, genes_to_bits, posture_from_index, posture_index, validate_genes, NUM_POSTURES,
)


def test_gene_meaning_and_bit_layout():
    genes = torch.tensor([0, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 3])
    bits = genes_to_bits(genes)
    assert bits.shape == (24,)
    # leg 1 = down-back: swing bit (2l) = 1, lift bit (2l+1) = 0
    assert bits[2].item() == 1 and bits[3].item() == 0
    # leg 2 = up-front: swing 0, lift 1
    assert bits[4].item() == 0 and bits[5].item() == 1
    # leg 11 = up-back
    assert bits[22].item() == 1 and bits[23].item() == 1


def test_bits_roundtrip_batched():
    g = torch.Generator().manual_seed(0)
    genes = torch.randint(0, 4, (3, 5, 12), generator=g)
    bits = genes_to_bits(genes)
    assert bits.shape == (3, 5, 24)
    assert torch.equal(bits_to_genes(bits), genes)


def test_index_roundtrip_and_range():
    g = torch.Generator().manual_seed(1)
    genes = torch.randint(0, 4, (100, 12), generator=g)
    idx = posture_index(genes)
    assert int(idx.min()) >= 0 and int(idx.max()) < NUM_POSTURES
    assert torch.equal(posture_from_index(idx), genes)
    assert posture_index(torch.full((12,), 3)).item() == NUM_POSTURES - 1


def test_validate_names_the_leg():
    bad = torch.zeros(12, dtype=torch.int64)
    bad[7] = 4
    with pytest.raises(ValueError, match="leg 7 has gene 4"):
        validate_genes(bad)
    with pytest.raises(ValueError, match=r"shape \[\.\.\., 12\]"):
        validate_genes(torch.zeros(11, dtype=torch.int64))
    with pytest.raises(ValueError, match="integer"):
        validate_genes(torch.zeros(12))
