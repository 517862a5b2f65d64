# The paper's swimmer (§3.1): equal unit links and masses, kn = 7.5, kt = 0.3, dt = 0.05 s.
n_links: 3
link_length: 1.0
link_mass: 1.0
kn: 7.5
kt: 0.3
dt: 0.05
