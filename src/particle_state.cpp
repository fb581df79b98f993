#include "fractal/particle_state.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace fractal {

void require_supported(const ParticleState& state) {
  const auto refuse = [](const std::string& what) { throw std::invalid_argument("unsupported particle state: " + what); };
  if (!(std::isfinite(state.box_size) && state.box_size > 0.0)) refuse("the box size must be finite and positive");
  if (state.velocity.size() != state.position.size()) refuse("positions and velocities differ in number");
  if (state.size() > 1 && state.box_size < 1.0) refuse("a box smaller than a disk (side below 1) holds only one particle");
  for (std::size_t p = 0; p < state.size(); ++p) {
    const Vec2& x = state.position[p];
    const Vec2& v = state.velocity[p];
    if (!(std::isfinite(x.x()) && std::isfinite(x.y()))) refuse("particle " + std::to_string(p) + "'s position is not finite");
    if (!(supported_speed_component(v.x()) && supported_speed_component(v.y()))) {
      std::ostringstream out;
      out.precision(17);
      out << "particle " << p << "'s velocity (" << v.x() << ", " << v.y() << ") has a component that is not 0 or of size "
          << kMinSpeedComponent << " to " << kMaxSpeedComponent;
      refuse(out.str());
    }
  }
}

}  // namespace fractal
