// Allocation-free bridge over Ruckig's fixed-size (std::array) 6-DoF instantiation.
//
// The Rust side owns `flowrt_ruckig6_input` / `flowrt_ruckig6_output` (mirrored #[repr(C)] structs in
// ruckig6.rs); each update copies them in place into the persistent InputParameter<6> and out of
// OutputParameter<6>. Built without WITH_CLOUD_CLIENT, so Trajectory<6> uses std::array storage.
#include <cmath>
#include <cstdint>
#include <new>

#include <ruckig/ruckig.hpp>

namespace {
constexpr std::size_t kDofs = 6;

struct Ruckig6 {
    ruckig::Ruckig<kDofs> otg;
    ruckig::InputParameter<kDofs> input;
    ruckig::OutputParameter<kDofs> output;

    explicit Ruckig6(double delta_time_s) : otg(delta_time_s) {}
};

void copy_in(std::array<double, kDofs>& to, const double* from) {
    for (std::size_t i = 0; i < kDofs; ++i) {
        to[i] = from[i];
    }
}

void copy_out(double* to, const std::array<double, kDofs>& from) {
    for (std::size_t i = 0; i < kDofs; ++i) {
        to[i] = from[i];
    }
}
}  // namespace

extern "C" {

struct flowrt_ruckig6_input {
    double current_position[kDofs];
    double current_velocity[kDofs];
    double current_acceleration[kDofs];
    double target_position[kDofs];
    double target_velocity[kDofs];
    double target_acceleration[kDofs];
    double max_velocity[kDofs];
    double max_acceleration[kDofs];
    double max_jerk[kDofs];
    double minimum_duration_s;
    int32_t control_interface;
    int32_t synchronization;
};

struct flowrt_ruckig6_output {
    double new_position[kDofs];
    double new_velocity[kDofs];
    double new_acceleration[kDofs];
    double time_s;
    double duration_s;
    double calculation_duration_us;
    uint8_t new_calculation;
};

void* flowrt_ruckig6_new(double delta_time_s) {
    return new (std::nothrow) Ruckig6(delta_time_s);
}

void flowrt_ruckig6_delete(void* handle) {
    delete static_cast<Ruckig6*>(handle);
}

void flowrt_ruckig6_reset(void* handle) {
    static_cast<Ruckig6*>(handle)->otg.reset();
}

int32_t flowrt_ruckig6_update(void* handle, const flowrt_ruckig6_input* in, flowrt_ruckig6_output* out) {
    auto& r = *static_cast<Ruckig6*>(handle);
    auto& input = r.input;
    copy_in(input.current_position, in->current_position);
    copy_in(input.current_velocity, in->current_velocity);
    copy_in(input.current_acceleration, in->current_acceleration);
    copy_in(input.target_position, in->target_position);
    copy_in(input.target_velocity, in->target_velocity);
    copy_in(input.target_acceleration, in->target_acceleration);
    copy_in(input.max_velocity, in->max_velocity);
    copy_in(input.max_acceleration, in->max_acceleration);
    copy_in(input.max_jerk, in->max_jerk);
    // A minimum of zero constrains nothing, so zero (or less) means "none".
    if (in->minimum_duration_s > 0.0) {
        input.minimum_duration = in->minimum_duration_s;
    } else {
        input.minimum_duration.reset();
    }
    input.control_interface = static_cast<ruckig::ControlInterface>(in->control_interface);
    input.synchronization = static_cast<ruckig::Synchronization>(in->synchronization);

    const ruckig::Result result = r.otg.update(input, r.output);
    if (result < 0) {
        return static_cast<int32_t>(result);
    }

    copy_out(out->new_position, r.output.new_position);
    copy_out(out->new_velocity, r.output.new_velocity);
    copy_out(out->new_acceleration, r.output.new_acceleration);
    out->time_s = r.output.time;
    out->duration_s = r.output.trajectory.get_duration();
    out->calculation_duration_us = r.output.calculation_duration;
    out->new_calculation = r.output.new_calculation ? 1 : 0;
    return static_cast<int32_t>(result);
}

}  // extern "C"
