#include "physics/world.h"

#include <cmath>
#include <stdexcept>
#include <vector>

#include <btBulletDynamicsCommon.h>

#include "physics/param_checks.h"

namespace spikefly::physics {
namespace {

btVector3 Bt(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
Eigen::Vector3d Eig(const btVector3& v) { return {v.x(), v.y(), v.z()}; }

// Collision margin of boxes: small, so contacts and ray hits sit within a few
// millimetres of the geometry the camera renders.
constexpr double kBoxMargin = 0.005;

bool Finite(const Eigen::Vector3d& v) { return v.allFinite(); }

}  // namespace

void Validate(const WorldParams& p) {
  check::InRange("dt_ms", p.dt_ms, 1e-3, 100.0);
  check::NonNegative("gravity_mps2", p.gravity_mps2);
  check::InRange("ground_restitution", p.ground_restitution, 0.0, 1.0);
}

struct World::Impl {
  // Bullet's collision configuration preallocates pools; a handful of bodies
  // needs a handful of manifolds, and large pools would dominate set-up time.
  static btDefaultCollisionConstructionInfo SmallPools() {
    btDefaultCollisionConstructionInfo info;
    info.m_defaultMaxPersistentManifoldPoolSize = 64;
    info.m_defaultMaxCollisionAlgorithmPoolSize = 64;
    return info;
  }

  btDefaultCollisionConfiguration config{SmallPools()};
  btCollisionDispatcher dispatcher{&config};
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  btDiscreteDynamicsWorld dynamics{&dispatcher, &broadphase, &solver, &config};

  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btRigidBody>> bodies;
  btRigidBody* ground = nullptr;
  btRigidBody* uav = nullptr;
  btRigidBody* ball = nullptr;
  std::vector<btRigidBody*> walls;

  UavParams uav_params;
  UavCommand uav_command;
  Eigen::Vector3d v_air_W = Eigen::Vector3d::Zero();
  BallParams ball_params;
  double ball_drag_k = 0.0;
  WallParams wall_params;
  Eigen::Vector2d window_yz = Eigen::Vector2d::Zero();
  std::array<Box, 4> wall_boxes{};
  int n_wall_boxes = 0;

  double uav_yaw_rad = 0.0;
  std::int64_t steps = 0;
  Contacts contacts;
  Contacts contacts_ever;

  ~Impl() {
    for (auto& b : bodies) dynamics.removeRigidBody(b.get());
  }

  btRigidBody* AddBody(std::unique_ptr<btCollisionShape> shape, double mass,
                       const Eigen::Vector3d& p_W, BodyKind kind) {
    btVector3 inertia(0, 0, 0);
    if (mass > 0.0) shape->calculateLocalInertia(mass, inertia);
    btTransform pose;
    pose.setIdentity();
    pose.setOrigin(Bt(p_W));
    btRigidBody::btRigidBodyConstructionInfo info(mass, nullptr, shape.get(), inertia);
    info.m_startWorldTransform = pose;
    auto body = std::make_unique<btRigidBody>(info);
    body->setUserIndex(static_cast<int>(kind));
    body->setDamping(0.0, 0.0);
    if (mass > 0.0) body->setActivationState(DISABLE_DEACTIVATION);
    dynamics.addRigidBody(body.get());
    shapes.push_back(std::move(shape));
    bodies.push_back(std::move(body));
    return bodies.back().get();
  }

  static BodyKind KindOf(const btCollisionObject* o) { return static_cast<BodyKind>(o->getUserIndex()); }

  void DetectContacts() {
    contacts = Contacts{};
    const int n = dispatcher.getNumManifolds();
    for (int i = 0; i < n; ++i) {
      const btPersistentManifold* m = dispatcher.getManifoldByIndexInternal(i);
      // Touching: overlapping, or pushed apart by the solver this step (it
      // resolves contacts a hair before they overlap).
      bool touching = false;
      for (int j = 0; j < m->getNumContacts(); ++j) {
        const btManifoldPoint& pt = m->getContactPoint(j);
        if (pt.getDistance() <= 0.0 || pt.getAppliedImpulse() > 0.0) touching = true;
      }
      if (!touching) continue;
      BodyKind a = KindOf(m->getBody0());
      BodyKind b = KindOf(m->getBody1());
      if (a > b) std::swap(a, b);  // order: ground < uav < ball < wall
      if (a == BodyKind::kUav && b == BodyKind::kBall) contacts.uav_ball = true;
      if (a == BodyKind::kUav && b == BodyKind::kWall) contacts.uav_wall = true;
      if (a == BodyKind::kGround && b == BodyKind::kUav) contacts.uav_ground = true;
      if (a == BodyKind::kGround && b == BodyKind::kBall) contacts.ball_ground = true;
      if (a == BodyKind::kBall && b == BodyKind::kWall) contacts.ball_wall = true;
    }
    contacts_ever.uav_ball |= contacts.uav_ball;
    contacts_ever.uav_wall |= contacts.uav_wall;
    contacts_ever.uav_ground |= contacts.uav_ground;
    contacts_ever.ball_ground |= contacts.ball_ground;
    contacts_ever.ball_wall |= contacts.ball_wall;
  }
};

World::World(const WorldParams& p) : params_(p) {
  Validate(p);
  impl_ = std::make_unique<Impl>();
  impl_->dynamics.setGravity(btVector3(0, 0, -p.gravity_mps2));
  auto plane = std::make_unique<btStaticPlaneShape>(btVector3(0, 0, 1), 0.0);
  impl_->ground = impl_->AddBody(std::move(plane), 0.0, Eigen::Vector3d::Zero(), BodyKind::kGround);
  impl_->ground->setRestitution(p.ground_restitution);
  impl_->ground->setFriction(0.5);
}

World::~World() = default;
World::World(World&&) noexcept = default;
World& World::operator=(World&&) noexcept = default;

void World::AddUav(const UavParams& p, const Eigen::Vector3d& p_W, double yaw_rad) {
  if (!std::isfinite(yaw_rad)) throw std::invalid_argument("yaw_rad: must be finite");
  if (impl_->uav) throw std::logic_error("World::AddUav: the world already has a UAV");
  Validate(p, dt_s());
  impl_->uav_params = p;
  auto box = std::make_unique<btBoxShape>(btVector3(0.5 * p.span_m, 0.5 * p.span_m, 0.5 * p.height_m));
  box->setMargin(kBoxMargin);
  btRigidBody* b = impl_->AddBody(std::move(box), p.mass_kg, p_W, BodyKind::kUav);
  if (yaw_rad != 0.0) {
    btTransform pose = b->getWorldTransform();
    pose.setRotation(btQuaternion(btVector3(0, 0, 1), yaw_rad));
    b->setCenterOfMassTransform(pose);
  }
  impl_->uav_yaw_rad = yaw_rad;
  // The attitude loop keeps the body level and on its heading: no rotation.
  b->setAngularFactor(btVector3(0, 0, 0));
  b->setRestitution(0.3);
  impl_->uav = b;
  impl_->uav_command = UavCommand{};
  impl_->uav_command.p_ref_W = p_W;
}

void World::AddBall(const BallParams& p, const Eigen::Vector3d& p_W, const Eigen::Vector3d& v_W) {
  if (impl_->ball) throw std::logic_error("World::AddBall: the world already has a ball");
  Validate(p);
  impl_->ball_params = p;
  impl_->ball_drag_k = DragConstant(p);
  auto sphere = std::make_unique<btSphereShape>(p.radius_m);
  btRigidBody* b = impl_->AddBody(std::move(sphere), p.mass_kg, p_W, BodyKind::kBall);
  b->setRestitution(p.restitution);
  b->setFriction(0.6);
  b->setRollingFriction(0.01);
  impl_->ball = b;
  SetBallState(p_W, v_W);
}

void World::AddWall(const WallParams& p, const Eigen::Vector2d& window_yz) {
  if (impl_->n_wall_boxes > 0) throw std::logic_error("World::AddWall: the world already has a wall");
  Validate(p);
  impl_->wall_params = p;
  impl_->window_yz = window_yz;
  for (const Box& piece : WallPieces(p, window_yz)) {
    const Eigen::Vector3d half = 0.5 * (piece.hi_W - piece.lo_W);
    if (half.minCoeff() <= 1e-6) continue;  // a window flush with the wall's edge
    impl_->wall_boxes[static_cast<std::size_t>(impl_->n_wall_boxes++)] = piece;
    auto box = std::make_unique<btBoxShape>(Bt(half));
    box->setMargin(kBoxMargin);
    btRigidBody* b = impl_->AddBody(std::move(box), 0.0, 0.5 * (piece.hi_W + piece.lo_W), BodyKind::kWall);
    b->setRestitution(0.5);
    impl_->walls.push_back(b);
  }
}

bool World::has_uav() const { return impl_->uav != nullptr; }
bool World::has_ball() const { return impl_->ball != nullptr; }
bool World::has_wall() const { return impl_->n_wall_boxes > 0; }

void World::SetUavCommand(const UavCommand& cmd) { impl_->uav_command = cmd; }
const UavCommand& World::uav_command() const { return impl_->uav_command; }

void World::SetWind(const Eigen::Vector3d& v_air_W) { impl_->v_air_W = v_air_W; }

void World::Step() {
  Impl& w = *impl_;
  if (w.uav) {
    const BodyState s = uav();
    Eigen::Vector3d f = Eigen::Vector3d::Zero();
    if (w.uav_command.thrust_on) {
      // Thrust cancels gravity and adds the commanded acceleration.
      const Eigen::Vector3d a = ControlAcceleration(w.uav_params, s.p_W, s.v_W, w.uav_command);
      f = w.uav_params.mass_kg * (a + Eigen::Vector3d(0, 0, params_.gravity_mps2));
    }
    if (w.uav_params.drag_n_per_mps > 0.0) f += w.uav_params.drag_n_per_mps * (w.v_air_W - s.v_W);
    w.uav->applyCentralForce(Bt(f));
  }
  if (w.ball && w.ball_drag_k > 0.0) {
    const btVector3 v = w.ball->getLinearVelocity();
    w.ball->applyCentralForce(-w.ball_drag_k * v.length() * v);
  }
  const double dt = dt_s();
  w.dynamics.stepSimulation(dt, 1, dt);
  ++w.steps;
  w.DetectContacts();
}

std::int64_t World::steps() const { return impl_->steps; }

BodyState World::uav() const {
  if (!impl_->uav) return {};
  return {Eig(impl_->uav->getWorldTransform().getOrigin()), Eig(impl_->uav->getLinearVelocity())};
}

// Bullet integrates semi-implicit Euler (v += a dt, then p += v dt). Starting
// the stored velocity half a step back turns that into leapfrog, which is
// exact for constant gravity: the stored velocity is v(t - dt/2).
BodyState World::ball() const {
  if (!impl_->ball) return {};
  const Eigen::Vector3d half_step(0, 0, -0.5 * dt_s() * params_.gravity_mps2);
  return {Eig(impl_->ball->getWorldTransform().getOrigin()),
          Eig(impl_->ball->getLinearVelocity()) + half_step};
}

void World::SetBallState(const Eigen::Vector3d& p_W, const Eigen::Vector3d& v_W) {
  btRigidBody* b = impl_->ball;
  if (!b) throw std::logic_error("World::SetBallState: the world has no ball");
  btTransform pose;
  pose.setIdentity();
  pose.setOrigin(Bt(p_W));
  b->setWorldTransform(pose);
  const Eigen::Vector3d half_step(0, 0, -0.5 * dt_s() * params_.gravity_mps2);
  b->setLinearVelocity(Bt(v_W - half_step));
  b->setAngularVelocity(btVector3(0, 0, 0));
}

Eigen::Vector3d World::camera_W() const {
  const double yaw = impl_->uav_yaw_rad;
  return uav().p_W + impl_->uav_params.camera_forward_m * Eigen::Vector3d(std::cos(yaw), std::sin(yaw), 0);
}

double World::uav_yaw_rad() const { return impl_->uav_yaw_rad; }

const Contacts& World::contacts() const { return impl_->contacts; }
const Contacts& World::contacts_ever() const { return impl_->contacts_ever; }

bool World::finite() const {
  const BodyState u = uav();
  const BodyState b = ball();
  return Finite(u.p_W) && Finite(u.v_W) && Finite(b.p_W) && Finite(b.v_W);
}

void World::Snapshot(Scene& scene) const {
  const Impl& w = *impl_;
  scene.has_ground = true;
  scene.n_boxes = 0;
  for (int i = 0; i < w.n_wall_boxes; ++i)
    scene.boxes[static_cast<std::size_t>(scene.n_boxes++)] = w.wall_boxes[static_cast<std::size_t>(i)];
  scene.n_spheres = 0;
  if (w.ball) {
    Sphere& s = scene.spheres[static_cast<std::size_t>(scene.n_spheres++)];
    s.c_W = Eig(w.ball->getWorldTransform().getOrigin());
    s.radius_m = w.ball_params.radius_m;
    s.albedo = 0.5;
  }
}

std::optional<RayHit> World::RayTest(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const {
  // Closest hit that is not the UAV.
  struct NotUav : btCollisionWorld::ClosestRayResultCallback {
    using ClosestRayResultCallback::ClosestRayResultCallback;
    bool needsCollision(btBroadphaseProxy* proxy) const override {
      const auto* o = static_cast<const btCollisionObject*>(proxy->m_clientObject);
      return o->getUserIndex() != static_cast<int>(BodyKind::kUav) &&
             ClosestRayResultCallback::needsCollision(proxy);
    }
  };
  NotUav cb(Bt(from), Bt(to));
  impl_->dynamics.rayTest(Bt(from), Bt(to), cb);
  if (!cb.hasHit()) return std::nullopt;
  return RayHit{cb.m_closestHitFraction * (to - from).norm(), Impl::KindOf(cb.m_collisionObject)};
}

}  // namespace spikefly::physics
