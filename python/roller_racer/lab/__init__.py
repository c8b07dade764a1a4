"""The lab: what the project runs on the env, apart from the env library.

The library (``roller_racer``: the envs, the SB3 adapter, the parameters, the gaits, the
analysis and the bound, the renderer, the policies and the tasks) imports nothing from here.
The lab is the command line (``cli``) and what its commands run: training (``train``) and
the agents it writes (``agents``, the one agent loader), the comparison with the bound
(``compare``, ``reproduce``), the vehicles around Table II (``robustness``), the adaptive
stroke (``adaptive``) and the teacher and its student (``teacher``), the RL benchmark of
every task's record (``benchmark``, with ``grid``), the env's throughput
(``throughput``), tuning (``tune``), Ray RLlib (``rllib``) and rl-zoo3's hook (``zoo``).

The configs the commands train from stay with the package's data, ``roller_racer/configs``.
"""
