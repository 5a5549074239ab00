"""Frequency-domain analyses of the hybridsim units.

Modules
-------
seat_response
    Analytic transfer functions of the ``seat_mannequin`` model (transmissibility, apparent
    mass), its natural frequencies, and :func:`~hybridsim.analysis.seat_response.plot_seat_response`.
rig_response
    Tracking response of the ``mast_rig`` FMU to sine demands, and its two-port (tracking and
    compliance), measured by simulation.
coupled_frf
    Hub-to-floor and hub-to-seat frequency responses of the airframe with and without the
    seats (the paper's Fig. 13), in closed form from the modal data and the seat model.
loop_margins
    Stability margins of the hybrid loop (airframe, rig, seat; 4x4 characteristic loci):
    tolerable extra delay, gain margin, Nyquist and Bode figure, co-simulation cross-check.
rig_loop
    The coupled loop with the rig model measured by co-simulation: stability, tracking error,
    accuracy against the ideal rig.
delay_stability
    The analytic critical delay of a two-DOF loop with a delayed, compensated coupling (the
    reference of ``critical-delay`` and ``sweep``).
"""
