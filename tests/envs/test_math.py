import math

import torch

from gaitspan.envs.math import projected_gravity, quat_rotate, quat_rotate_inverse


def test_projected_gravity_of_level_and_tilted_frames():
    level = torch.tensor([1.0, 0.0, 0.0, 0.0])
    assert torch.allclose(projected_gravity(level), torch.tensor([0.0, 0.0, -1.0]))
    # pitched 90 deg about y: the frame x axis points down (R_y(90) maps x to -z), so gravity is along +x
    h = math.sqrt(0.5)
    pitched = torch.tensor([h, 0.0, h, 0.0])
    assert torch.allclose(projected_gravity(pitched), torch.tensor([1.0, 0.0, 0.0]), atol=1e-6)
    # rolled 90 deg about x: frame y maps to world z, so gravity is along the frame's -y
    rolled = torch.tensor([h, h, 0.0, 0.0])
    assert torch.allclose(projected_gravity(rolled), torch.tensor([0.0, -1.0, 0.0]), atol=1e-6)


def test_projected_gravity_matches_the_general_rotation_on_random_quaternions():
    q = torch.nn.functional.normalize(torch.randn(64, 3, 4, generator=torch.Generator().manual_seed(0)), dim=-1)
    g = torch.tensor([0.0, 0.0, -1.0]).expand(64, 3, 3)
    assert torch.allclose(projected_gravity(q), quat_rotate_inverse(q, g), atol=1e-6)
    assert torch.allclose(quat_rotate(q, quat_rotate_inverse(q, g)), g, atol=1e-6)
