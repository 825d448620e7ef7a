// windup behind an interface shaped like PX4's ControlAllocation classes: set the
// effectiveness, the actuator min/max and trim, set the control setpoint, allocate, read the
// actuator setpoint and the unallocated control; and, as PX4's desaturation orders its axes,
// axis priorities.
//
// Build (from the repository root, after `cargo build --release -p windup-capi`):
//   g++ -std=c++17 -Icrates/windup-capi/include crates/windup-capi/examples/px4_style.cpp
//       target/release/libwindup_c.a -lm -o px4_style && ./px4_style

#include <array>
#include <cstdio>
#include <stdexcept>

#include "windup.h"

template <size_t NUM_AXES, size_t NUM_ACTUATORS>
class ControlAllocationWindup {
public:
    using ActuatorVector = std::array<double, NUM_ACTUATORS>;
    using ControlVector = std::array<double, NUM_AXES>;
    using EffectivenessMatrix = std::array<std::array<double, NUM_ACTUATORS>, NUM_AXES>;

    ControlAllocationWindup(const ControlVector &axis_weights, const ActuatorVector &actuator_weights) {
        check(windup_create(NUM_AXES, NUM_ACTUATORS, axis_weights.data(), actuator_weights.data(), nullptr, &handle_));
    }
    ~ControlAllocationWindup() { windup_destroy(handle_); }
    ControlAllocationWindup(const ControlAllocationWindup &) = delete;
    ControlAllocationWindup &operator=(const ControlAllocationWindup &) = delete;

    void setEffectivenessMatrix(const EffectivenessMatrix &b) {
        effectiveness_ = b;
        check(windup_set_effectiveness(handle_, b[0].data(), WINDUP_LAYOUT_ROW_MAJOR));
    }
    void setActuatorMin(const ActuatorVector &min) { min_ = min; limits(); }
    void setActuatorMax(const ActuatorVector &max) { max_ = max; limits(); }
    void setActuatorTrim(const ActuatorVector &trim) { check(windup_set_trim(handle_, trim.data())); }
    void setControlSetpoint(const ControlVector &sp) { control_sp_ = sp; }
    // Each axis's priority level, 0 the highest; the next ticks meet the axes in that order.
    void setAxisPriorities(const std::array<uint32_t, NUM_AXES> &level) {
        check(windup_set_priorities(handle_, level.data(), nullptr));
    }

    // One tick; returns false (and keeps the previous setpoint) if the data was unusable.
    bool allocate() { return windup_allocate(handle_, control_sp_.data(), actuator_sp_.data()) == WINDUP_CODE_OK; }

    const ActuatorVector &getActuatorSetpoint() const { return actuator_sp_; }

    // B·u: the control the actuator setpoint produces.
    ControlVector getAllocatedControl() const {
        ControlVector c{};
        for (size_t r = 0; r < NUM_AXES; r++)
            for (size_t k = 0; k < NUM_ACTUATORS; k++) c[r] += effectiveness_[r][k] * actuator_sp_[k];
        return c;
    }

    // control setpoint − B·u, as PX4 reports it (the negative of windup's unmet demand).
    ControlVector getUnallocatedControl() const {
        ControlVector unmet{};
        check(windup_unmet(handle_, unmet.data()));
        for (auto &x : unmet) x = -x;
        return unmet;
    }

private:
    static void check(WindupCode code) {
        if (code != WINDUP_CODE_OK) throw std::runtime_error(windup_code_message(code));
    }
    void limits() { check(windup_set_actuator_limits(handle_, min_.data(), max_.data())); }

    WindupAllocator *handle_ = nullptr;
    EffectivenessMatrix effectiveness_{};
    ActuatorVector min_{}, max_{}, actuator_sp_{};
    ControlVector control_sp_{};
};

int main() {
    // A hexacopter's roll, pitch, yaw torque (N·m) and thrust (N) from six motor thrusts (N).
    const double l = 0.25, k = 0.016;
    const double c = 0.5, s = 0.8660254037844386; // cos 60°, sin 60°
    ControlAllocationWindup<4, 6>::EffectivenessMatrix b = {{
        {{-l, l, l * c, -l * c, -l * c, l * c}},
        {{0, 0, l * s, -l * s, l * s, -l * s}},
        {{-k, k, -k, k, k, -k}},
        {{1, 1, 1, 1, 1, 1}},
    }};
    ControlAllocationWindup<4, 6> alloc({{100, 100, 1, 10}}, {{1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3}});
    alloc.setEffectivenessMatrix(b);
    alloc.setActuatorMin({{0, 0, 0, 0, 0, 0}});
    alloc.setActuatorMax({{6, 6, 6, 6, 6, 6}});
    alloc.setActuatorTrim({{3, 3, 3, 3, 3, 3}});
    // A hard roll demand at full thrust: more than the motors can give.
    alloc.setControlSetpoint({{2.5, 0.3, 0.05, 30}});
    if (!alloc.allocate()) return 1;
    const auto u = alloc.getActuatorSetpoint();
    const auto missing = alloc.getUnallocatedControl();
    const auto got = alloc.getAllocatedControl();
    std::printf("actuator setpoint [N]: ");
    for (double x : u) std::printf("%.3f ", x);
    std::printf("\nallocated   roll %.3f pitch %.3f yaw %.3f thrust %.2f\n", got[0], got[1], got[2], got[3]);
    std::printf("unallocated roll %+.3f pitch %+.3f yaw %+.3f thrust %+.2f\n", missing[0], missing[1], missing[2],
                missing[3]);
    for (double x : u)
        if (x < 0 || x > 6) return 1;

    // The same tick with roll and pitch before thrust before yaw.
    alloc.setAxisPriorities({{0, 0, 2, 1}});
    if (!alloc.allocate()) return 1;
    const auto ordered = alloc.getUnallocatedControl();
    std::printf("with priorities [roll, pitch] > [thrust] > [yaw]:\n");
    std::printf("unallocated roll %+.3f pitch %+.3f yaw %+.3f thrust %+.2f\n", ordered[0], ordered[1], ordered[2],
                ordered[3]);
    for (double x : alloc.getActuatorSetpoint())
        if (x < 0 || x > 6) return 1;
    return 0;
}
