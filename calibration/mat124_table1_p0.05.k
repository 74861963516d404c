*KEYWORD
$ Made by `jamdem lsdyna` (src/calibration/lsdyna.rs, README "Calibration"): the
$   paper's JC-p model (docs/PHYSICS.md section 6, eq. 3) at one vacuum as
$   LS-DYNA MAT_124 with its curves.
$ Command: jamdem lsdyna calibration/table1.toml --vacuum 0.05 --out
$   calibration/mat124_table1_p0.05.k
$ Source: calibration/table1.toml (constants file in the form of
$   calibration/table1.toml).
$ Vacuum p = 0.05 MPa; reference rate eps0_dot = 1 /s; JC-p strain measure:
$   engineering_total (engineering total strain).
$ Units: mm, s, tonne, N, MPa (stress MPa, density t/mm^3, strain rate 1/s).
$ JC-p compression [MPa, 1/MPa]: alpha 0.0095 beta 0.6625 psi 2.28 gamma 2.125
$   upsilon 0.923 chi 1.25 xi 0.0896 mu 0.33
$ JC-p tension [MPa, 1/MPa]: alpha 0.0019 beta 0.0358 psi 0.105 gamma 5.375
$   upsilon 0.603 chi -1.81 xi 0.0314 mu -0.55
$ RO = 803.7 kg/m^3: the VPP bulk; default 0.57 x 1410 kg/m^3 (the paper's
$   packing fraction times POM's density).
$ E = 48.88 MPa: sigma_c(eps_y)/eps_y, eps_y = 0.001: the compression curve
$   reached at 0.001 elastic strain.
$ PR = 0.3: not given by JC-p; default 0.3, a dense granular packing's value.
$ Yield curves (LCIDC, LCIDT), at eps0_dot: a point at total strain eps has the
$   abscissa eps_p = eps - sigma(eps)/E (JC-p's eps is total strain); the first
$   point, eps_p = 0, is where E*eps meets sigma(eps), so a uniaxial test
$   follows E*eps, then JC-p.
$   First points at total strain: compression 9.999962e-4, tension 8.719044e-5.
$     Beyond the last point LS-DYNA extrapolates; Table 1 was fitted to 10 %
$     (compression) and 5 % (tension).
$ Stress and strain are JC-p's engineering measures, written as they are: no
$   conversion to true stress and logarithmic strain (about 5 % apart at 10 %
$   strain).
$ Rate curves (LCSRC, LCSRT): the factor 1 + (xi - mu p) ln(rate/eps0_dot)
$   against the effective strain rate [1/s]; the point at rate 0 holds the
$   lowest rate's factor. Linear interpolation between the tabulated rates
$   (LS-DYNA's) departs from the formula by at most 3.01e-3. SRFLAG = 0: total
$   strain rate (JC-p's rate is the test's total rate). C = P = 0: no
$   Cowper-Symonds term, the rate effect is in LCSRC/LCSRT.
$ PC = 0.01629, PT = 0.001421 MPa: by default the mean stress (pressure) of a
$   uniaxial test at first yield, sigma/3, so uniaxial tests use one branch from
$   first yield on, as JC-p picks the branch by the sign of I_sigma; between -PT
$   and PC LS-DYNA interpolates the two curves.
$ FAIL = 0, TDEL = 0, LCFAIL = 0, PCUTF = 0, K = 0: no failure, no element
$   deletion, no pressure cut-off, no viscoelastic part; EC = 0, RPCT = 0: one
$   modulus E.
$ Fields: 10 characters (4 significant digits) on the material and curve header
$   cards, 20 (14 significant digits, 13 if negative) on the curve points, each
$   with a blank column before it; the curves are made with E as written here.
$ Use: *INCLUDE this file in a deck and give the PART this MID; no curve id may
$   clash with the deck's (--mid moves them).
*MAT_PLASTICITY_COMPRESSION_TENSION
$      MID        RO         E        PR         C         P      FAIL      TDEL
         1 8.037E-10 4.888E+01 3.000E-01       0.0       0.0       0.0       0.0
$    LCIDC     LCIDT     LCSRC     LCSRT    SRFLAG    LCFAIL        EC      RPCT
      1001      1002      1003      1004       0.0         0       0.0       0.0
$       PC        PT     PCUTC     PCUTT     PCUTF
 1.629E-02 1.421E-03       0.0       0.0       0.0
$        K
       0.0
*DEFINE_CURVE_TITLE
jamdem JC-p compression yield stress [MPa] vs eff. plastic strain at p 0.05 MPa
$     LCID      SIDR       SFA       SFO      OFFA      OFFO    DATTYP     LCINT
      1001         0 1.000E+00 1.000E+00       0.0       0.0         0         0
$eff. plastic strain  yield stress [MPa]
                 0.0 4.8879815938515E-02
 8.9562801571697E-04 5.3981702591754E-02
 1.7986240955647E-03 5.8723254208796E-02
 3.6168163686847E-03 6.7610015898690E-02
 5.9034054364482E-03 7.8041542266411E-02
 8.1998878794053E-03 8.7989480454670E-02
 1.2812404593282E-02 1.0692966348036E-01
 1.7442884386608E-02 1.2499181118262E-01
 2.6739343591152E-02 1.5938088526448E-01
 3.6068417774604E-02 1.9217573917736E-01
 4.5420745821203E-02 2.2383394425960E-01
 5.4791021642702E-02 2.5461486210474E-01
 6.4175841344421E-02 2.8468487508469E-01
 7.3572843466840E-02 3.1415941134086E-01
 8.2980298196300E-02 3.4312302416483E-01
 9.2396886573707E-02 3.7164018427719E-01
 1.1125351687151E-01 4.2752809532054E-01
 1.3958658469192E-01 5.0900774025894E-01
 1.8690656372233E-01 6.4000716525268E-01
 2.3431943057926E-01 7.6646623328586E-01
 2.8180399003156E-01 8.8942096725736E-01
*DEFINE_CURVE_TITLE
jamdem JC-p tension yield stress [MPa] vs eff. plastic strain at p 0.05 MPa
$     LCID      SIDR       SFA       SFO      OFFA      OFFO    DATTYP     LCINT
      1002         0 1.000E+00 1.000E+00       0.0       0.0         0         0
$eff. plastic strain  yield stress [MPa]
                 0.0 4.2618687503228E-03
 1.8217749760478E-03 8.7116391707816E-03
 2.7884166889759E-03 1.0342192242860E-02
 4.7305608245182E-03 1.3170186897548E-02
 7.1675848150382E-03 1.6248454240932E-02
 9.6108555984222E-03 1.9021378349124E-02
 1.4509010662379E-02 2.3999558822906E-02
 1.9417268052999E-02 2.8483937569395E-02
 2.9252564206515E-02 3.6534661585554E-02
 3.9104197864127E-02 4.3786808401454E-02
 4.8966905551522E-02 5.0497656641609E-02
 5.8837838454413E-02 5.6806456348272E-02
 6.8715232831360E-02 6.2799419203110E-02
 7.8597900090961E-02 6.8534643553813E-02
 8.8484990721063E-02 7.4053653554422E-02
 9.8375870671950E-02 7.9387441555083E-02
 1.1816714308888E-01 8.9590045815630E-02
 1.4787301953109E-01 1.0396680532026E-01
 1.9742004781169E-01 1.2610806296476E-01
 2.4700088579757E-01 1.4659670221467E-01
 2.9660683588062E-01 1.6585786215513E-01
*DEFINE_CURVE_TITLE
jamdem JC-p compression yield scale factor vs strain rate [1/s] at p 0.05 MPa
$     LCID      SIDR       SFA       SFO      OFFA      OFFO    DATTYP     LCINT
      1003         0 1.000E+00 1.000E+00       0.0       0.0         0         0
$  strain rate [1/s]yield stress factor [-]
                 0.0 4.9504308910641E-01
 1.0000000000000E-03 4.9504308910641E-01
 1.7782794100389E-03 5.3712283168087E-01
 3.1622776601684E-03 5.7920257425534E-01
 5.6234132519035E-03 6.2128231682980E-01
 1.0000000000000E-02 6.6336205940427E-01
 1.7782794100389E-02 7.0544180197874E-01
 3.1622776601684E-02 7.4752154455320E-01
 5.6234132519035E-02 7.8960128712767E-01
 1.0000000000000E-01 8.3168102970214E-01
 1.7782794100389E-01 8.7376077227660E-01
 3.1622776601684E-01 9.1584051485107E-01
 5.6234132519035E-01 9.5792025742553E-01
 1.0000000000000E+00 1.0000000000000E+00
 1.7782794100389E+00 1.0420797425745E+00
 3.1622776601684E+00 1.0841594851489E+00
 5.6234132519035E+00 1.1262392277234E+00
 1.0000000000000E+01 1.1683189702979E+00
 1.7782794100389E+01 1.2103987128723E+00
 3.1622776601684E+01 1.2524784554468E+00
 5.6234132519035E+01 1.2945581980213E+00
 1.0000000000000E+02 1.3366379405957E+00
 1.7782794100389E+02 1.3787176831702E+00
 3.1622776601684E+02 1.4207974257447E+00
 5.6234132519035E+02 1.4628771683191E+00
 1.0000000000000E+03 1.5049569108936E+00
*DEFINE_CURVE_TITLE
jamdem JC-p tension yield scale factor vs strain rate [1/s] at p 0.05 MPa
$     LCID      SIDR       SFA       SFO      OFFA      OFFO    DATTYP     LCINT
      1004         0 1.000E+00 1.000E+00       0.0       0.0         0         0
$  strain rate [1/s]yield stress factor [-]
                 0.0 5.9313321406795E-01
 1.0000000000000E-03 5.9313321406795E-01
 1.7782794100389E-03 6.2703877956229E-01
 3.1622776601684E-03 6.6094434505663E-01
 5.6234132519035E-03 6.9484991055096E-01
 1.0000000000000E-02 7.2875547604530E-01
 1.7782794100389E-02 7.6266104153964E-01
 3.1622776601684E-02 7.9656660703398E-01
 5.6234132519035E-02 8.3047217252831E-01
 1.0000000000000E-01 8.6437773802265E-01
 1.7782794100389E-01 8.9828330351699E-01
 3.1622776601684E-01 9.3218886901133E-01
 5.6234132519035E-01 9.6609443450566E-01
 1.0000000000000E+00 1.0000000000000E+00
 1.7782794100389E+00 1.0339055654943E+00
 3.1622776601684E+00 1.0678111309887E+00
 5.6234132519035E+00 1.1017166964830E+00
 1.0000000000000E+01 1.1356222619773E+00
 1.7782794100389E+01 1.1695278274717E+00
 3.1622776601684E+01 1.2034333929660E+00
 5.6234132519035E+01 1.2373389584604E+00
 1.0000000000000E+02 1.2712445239547E+00
 1.7782794100389E+02 1.3051500894490E+00
 3.1622776601684E+02 1.3390556549434E+00
 5.6234132519035E+02 1.3729612204377E+00
 1.0000000000000E+03 1.4068667859320E+00
*END
