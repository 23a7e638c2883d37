"""The checkers of the exercise notebooks, one module per notebook of exercises/.

Check cells (tagged ``check`` in their metadata) call the ``check_*`` helpers, which compare the
student's function with the library on random cases and say exactly what differs: a shape, a
counter-example, the size of the error, and for common slips the likely mistake. Every
``check_*`` is importable from here. The student versions of the notebooks are generated from
solutions/ by :mod:`lgp_minimal.teaching.exercise_generation`.

- ``neural_networks_and_autoencoders``: 03_2, the VAE (Section 3.2.7)
- ``gaussian_processes``: 03_3, Gaussian processes (Section 3.3)
- ``latent_gp_dynamics``: 04_3, the latent GP objective and learning rate (Sections 4.4.2, 5.7.2)
- ``sampling_trajectories``: 04_6, moment matching (Section 4.6.2)
- ``planning_and_control``: 04_7, the CEM refit and the MPC loop (Section 4.7)
- ``environments_and_data``: 05_1, frame stacking and the CartPole reward (Sections 5.1, 5.2)
- ``representation_learning``: 05_5, the metrics of Section 5.3 on representations
- ``gp_dynamics_on_states``: 05_6, GP dynamics and mean propagation (Sections 4.2, 4.6.1)
- ``learning_dynamics_from_visual_input``: 05_7, the latent model's evidence and image errors
- ``control``: 05_8, the reward model's data and one MPC step in latent space
- ``transfer``: 05_9, transfer by new evidence and the plan error
- ``sparse_gps``: 06_1, the collapsed bound's trace term and the sparse predictive mean
- ``adding_a_system``: 06_2, an Acrobot variant through the registry and a reward on its encoding
- ``task_including_training``: 06_3, the image part of the k-step term
- ``compare``: shared by all: ``CheckFailed``, ``call_student`` and the comparison helpers
- ``fixtures``: shared by Chapter 5's checkers: random images and a tiny latent model
"""
from .adding_a_system import check_heavy_acrobot, check_tip_height_reward
from .control import check_latent_mpc_action, check_reward_data
from .environments_and_data import check_cartpole_reward, check_stack_frames
from .gaussian_processes import check_mll, check_posterior, check_rbf
from .gp_dynamics_on_states import check_dynamics_mean, check_mean_propagation
from .latent_gp_dynamics import check_logistic_lr, check_sod_terms
from .learning_dynamics_from_visual_input import check_image_errors, check_set_evidence
from .neural_networks_and_autoencoders import check_reparametrize, check_vae_loss
from .planning_and_control import check_cem_refit, check_mpc_loop
from .representation_learning import check_frame_errors, check_reconstruction_error, check_svr_regression
from .sampling_trajectories import check_mm_mean, check_monte_carlo_mean
from .sparse_gps import check_sparse_mean, check_trace_term
from .task_including_training import check_multistep_image_term
from .transfer import check_plan_error, check_update_evidence

__all__ = ["check_reparametrize", "check_vae_loss", "check_rbf", "check_posterior", "check_mll",
           "check_sod_terms", "check_logistic_lr", "check_mm_mean", "check_monte_carlo_mean", "check_cem_refit", "check_mpc_loop",
           "check_stack_frames", "check_cartpole_reward", "check_reconstruction_error",
           "check_svr_regression", "check_frame_errors", "check_dynamics_mean", "check_mean_propagation",
           "check_set_evidence",
           "check_image_errors", "check_reward_data", "check_latent_mpc_action", "check_update_evidence",
           "check_plan_error", "check_trace_term", "check_sparse_mean", "check_heavy_acrobot",
           "check_tip_height_reward", "check_multistep_image_term"]
