#include "particles/particle_store.hpp"

namespace flexdem {
template struct ParticleStore<2>;
template struct ParticleStore<3>;
}  // namespace flexdem
