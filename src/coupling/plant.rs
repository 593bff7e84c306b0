//! The coupled aeroelastic plant: Section V of the paper as a fixed-step model.
//!
//! # The step
//! One call of [`CoupledPlant::step`] advances from `t_n` to `t_{n+1} = (n+1) dt`:
//! 1. **motion**: the prescribed rigid-body motion (from the inputs, else from the config) gives
//!    the body kinematics at `t_{n+1}` (Eqs. 22–24; [`super::motion`]);
//! 2. **structure**: Newmark with Newton–Raphson (Eq. 19) under the aerodynamic nodal loads of
//!    the last aerodynamic solve, the body's inertial terms and gravity;
//! 3. **geometry**: the beam moves the lattice of every attached surface (rigid sections,
//!    [`super::mapping`]) and gives its velocities;
//! 4. **aerodynamics**: the UVLM sheds and convects the wake and solves non-penetration (Eq. 12)
//!    at `t_{n+1}`, marched explicitly as in the paper; loads by Eq. (11);
//! 5. **loads**: panel forces go back to the beam nodes as statically equivalent forces and
//!    moments for the next step.
//!
//! # Coupling: loose by default, strong on request
//! With `coupling.sub_iterations = 0` the scheme is the paper's: loosely coupled (staggered),
//! one structural and one aerodynamic solve a step, the structure lagging the aerodynamics by one
//! step. It costs one solve of each and is stable for the paper's cases at the paper's time steps
//! (Δt V/Δc ≤ 1), because the beam's added-mass ratio is small at these air densities; its error
//! is first order in Δt in the load lag. With `sub_iterations = k > 0`, each step repeats the
//! structural solve from the same start with the new loads, under-relaxed by
//! `coupling.relaxation`, until the displacement change falls below `coupling.tolerance` or `k`
//! repeats: a strongly coupled step at up to `k + 1` structural solves, which removes the lag
//! (needed for light structures in dense air, where the staggered scheme can go unstable).
//! The wake is shed once a step either way.
//!
//! The plant is deterministic (all linear algebra sequential, fixed order of every sum), and a
//! [`CoupledPlant::snapshot`] restored with [`CoupledPlant::restore`] continues bit-identically.
