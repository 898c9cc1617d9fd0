"""Everything that turns a protocol into results, one file a job:

- :mod:`~marl_robobo.experiments.protocols`: protocol records, loading and validation;
- :mod:`~marl_robobo.experiments.runs`: run folders, their files and seeds;
- :mod:`~marl_robobo.experiments.training`: the training driver, epoch by epoch, resumable;
- :mod:`~marl_robobo.experiments.single_agent` and :mod:`~marl_robobo.experiments.chase`:
  one epoch of a single-robot task and of predator-prey;
- :mod:`~marl_robobo.experiments.refinement`: rollout refinement of greedy policies;
- :mod:`~marl_robobo.experiments.policies`: greedy, random and Braitenberg policies;
- :mod:`~marl_robobo.experiments.evaluation` and :mod:`~marl_robobo.experiments.rendering`:
  greedy evaluation and GIF frames;
- :mod:`~marl_robobo.experiments.reproduce`: the paper's three tasks, figures and report.
"""
