// The live map as a robot navigates it: the live nodes, with edges into superseded nodes
// followed to the survivor and the out-edges of superseded nodes re-attached to it, poses
// composed (Section IV of the paper: n+ keeps connectivity with every neighbour of n-).
// Nothing is rewritten in the state; this is a view of it.
#pragma once
#include <vector>

#include "xmap/storage/repository.h"

namespace xmap {

// One out-edge of a live node in the live map. Poses follow the state's convention: `pose` is
// the pose of `to` in the frame of the live node (p_node = pose · p_to).
struct LiveEdge {
  Uuid to;          // live: the end of the supersession chain of `target`
  EdgeKind kind = EdgeKind::odometry;
  Pose pose;
  Uuid from;        // whose edge it is: the live node itself, or a node superseded into it
  Uuid target;      // the edge's own target
  bool operator==(const LiveEdge&) const = default;
};

// The live out-edges of live node `id` in `state`, sorted by (to, kind, from, target): its own
// edges and those of every node whose supersession chain ends at it, each target resolved to
// the live end of its chain. Edges whose chain ends at a deleted node, and edges that would
// loop back to `id`, drop out. Not found when `id` is not live.
Result<std::vector<LiveEdge>> live_edges(const Repository& repo, const Oid& state, const Uuid& id);

}  // namespace xmap
