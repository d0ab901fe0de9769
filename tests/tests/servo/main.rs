//! flowrt-servo against flowrt-ursim as real processes: the h_e cadence in both modes, link and
//! controller faults, motion limits, speed scaling, the robot clock, the servo thread's
//! allocations, the RTDE codec and client against the simulator, and `[rt.<service>]` applied by
//! every service.

mod cadence;
mod faults;
mod motion;
mod robot_clock;
mod rt_sections;
mod rtde_ursim;
mod speed_scaling;
mod tick_alloc;
