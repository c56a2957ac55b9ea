# The paper's known and measured parameters (section 4.1, Table 1), SI units.
#   demrun derive scenarios/parameters/paper_table1.yaml [--json]
# prints the derived ones (Eq. 24-26): kr_c, kr_m, kr_cm, kr_cw, kr_mw, E_cm, E_cw, E_mw.
# Where the text and Table 1 disagree, Table 1 stands (see dem_core/calibration/derived.py).

# ---- known parameters (section 4.1.1); E_w and the Poisson's ratios are not printed in Table 1
wall_effective_modulus: 206.0e9   # E_w [Pa]: steel plates, manufacturer, sec. 4.1.1(a)
wall_poisson_ratio: 0.3           # nu_w [-]: steel, sec. 4.1.1(a)
clast_poisson_ratio: 0.25         # nu_c [-]: similar rock clasts (Blake et al. 2019), sec. 4.1.1(b)
membrane_poisson_ratio: 0.48      # nu_m [-]: nearly incompressible rubber, sec. 4.1.1(b)
damping_coefficient: 0.5          # zeta [-]: sec. 4.1.1(c), Table 1
clast_density: 2710.0             # rho_c [kg/m^3]: sec. 4.1.1(d), Table 1
membrane_density: 809.0           # rho_m [kg/m^3]: Table 1; the rubber's 941 reduced for the
                                  #   initial overlap of bonded particles (sec. 3.3)

# ---- measured parameters (sections 4.2-4.4, Table 1)
clast_effective_modulus: 2.0e9        # E_c [Pa]: triaxial calibration, sec. 4.4 (trials 0.2, 2, 20 GPa)
membrane_effective_modulus: 1.06e6    # E_m [Pa]: membrane tensile test, sec. 4.2
bond_normal_stiffness: 3.4e8          # kn_bar [Pa/m]: tensile + suspension tests, sec. 4.2
bond_tangential_stiffness: 2.4e8      # kt_bar [Pa/m]: tensile + suspension tests, sec. 4.2
clast_clast_friction_coefficient: 0.65        # mu_c [-]: sliding tests, sec. 4.3 (Table 1;
                                              #   the text swaps mu_c and mu_cm)
clast_membrane_friction_coefficient: 0.97     # mu_cm [-]: sliding tests, sec. 4.3 (Table 1)
clast_wall_friction_coefficient: 0.43         # mu_cw [-]: sliding tests, sec. 4.3 (Table 1)
membrane_membrane_friction_coefficient: 0.9   # mu_m (Table 1: mu_mm) [-]: sliding tests, sec. 4.3
membrane_wall_friction_coefficient: 0.64      # mu_mw [-]: sliding tests, sec. 4.3 (Table 1)
