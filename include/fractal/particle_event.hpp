// The one pending event of a particle in the elastic phase, and the total order in which
// the events of the whole gas are processed (DESIGN.md §3).
#pragma once

#include <cstdint>

namespace fractal {

// 16 bytes: the event list is the hottest structure of the elastic phase.
struct ParticleEvent {
  static constexpr std::uint32_t kNoPartner = UINT32_MAX;

  double time;
  std::uint32_t owner;    // the particle whose next event this is
  std::uint32_t partner;  // the other particle of a collision, kNoPartner for a cell crossing

  // A total order: time, then the pair (lower id, higher id; a crossing's partner sorts
  // last), then the owner, so that equal times never depend on the event list's layout.
  bool before(const ParticleEvent& o) const {
    if (time != o.time) return time < o.time;
    const std::uint32_t lo = owner < partner ? owner : partner, hi = owner < partner ? partner : owner;
    const std::uint32_t olo = o.owner < o.partner ? o.owner : o.partner;
    const std::uint32_t ohi = o.owner < o.partner ? o.partner : o.owner;
    if (lo != olo) return lo < olo;
    if (hi != ohi) return hi < ohi;
    return owner < o.owner;
  }
};

}  // namespace fractal
