"""A planar double integrator around a disk, brought as expressions (no Rust, no file)."""
import feasible

di = feasible.System(
    name="double-integrator",
    states=["px", "py", "vx", "vy"], controls=["ax", "ay"],
    f=["vx", "vy", 0, 0], g=[[0, 0], [0, 0], [1, 0], [0, 1]],
    dt=0.1, t_f=30.0, start=[0, 0, 0, 0], bounds=([-1, -1], [1, 1]),
    parameters={"gx": 10.0, "gy": 0.3},
    reference=["-0.5*(px - gx) - vx", "-0.5*(py - gy) - vy"],
    goal=dict(distance="sqrt((px - gx)^2 + (py - gy)^2)", radius=0.2, speed="sqrt(vx^2 + vy^2)"),
    barriers={"disk": dict(parameters=["cx", "cy", "r"], b="(px - cx)^2 + (py - cy)^2 - r^2",
                           gains=[3, 3], clearance="sqrt((px - cx)^2 + (py - cy)^2) - r")},
    obstacles=[dict(type="disk", params=dict(cx=5, cy=0, r=2))],
    training=dict(band=[[0, 10], [-4, 4], [-2.5, 2.5], [-2.5, 2.5]], horizon=30),
)

if __name__ == "__main__":
    print("plain:  ", di.simulate().summary)
    model = di.train(seed=1, progress=False)
    print("learned:", di.simulate(model=model).summary)
