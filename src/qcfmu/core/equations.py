"""The model's equations of motion as text: the one wording that the README, docs/model.md and
the car FMU's documentation page show (tests/test_readme.py keeps them equal).

Coordinates are positive upward from static equilibrium [m]; ' is d/dt; F_act [N] pushes the
sprung mass up and the wheel down.
"""

EQUATIONS = """\
M_h z_h'' = - C_p (z_h' - z_b') - K_p (z_h - z_b)
M_b z_b'' =   C_p (z_h' - z_b') + K_p (z_h - z_b) - C_c (z_b' - z_s') - K_c (z_b - z_s)
M_s z_s'' =   C_c (z_b' - z_s') + K_c (z_b - z_s) - C_s (z_s' - z_u') - K_s (z_s - z_u) + F_act
M_u z_u'' =   C_s (z_s' - z_u') + K_s (z_s - z_u) - K_t (z_u - z_y) - F_act"""
