//! Linear-systems toolkit against independent implementations.
//!
//! Every reference number below was computed by oracles/lti/lti_ref.py
//! (numpy 2.4, scipy 1.17, python-control 0.10.2, slycot 0.7.1) and pasted
//! here; the methods are named at each test: numpy.linalg.eigvals,
//! python-control `ss(...)(jω)`, `series`, `parallel`, `feedback(sign=±1)`,
//! scipy.linalg.solve_continuous_are / solve_continuous_lyapunov,
//! control.linfnorm (SLICOT AB13DD), control.sample_system (scipy
//! cont2discrete), control.hsvd / control.balred (SLICOT AB09AD).
//! The test systems are random (numpy default_rng(20240611)), rounded to 6
//! decimals before the references were computed.

use maglev::lti::{
    self, balanced_truncation, block_diag, c2d_tustin, c2d_zoh, care, care_general,
    feedback_negative, feedback_positive, gramians, hankel_singular_values, hinf_norm, lyapunov,
    parallel, rga, rga_number, sensitivity_peaks, series, sylvester, Iso14839Zone, LtiError,
    SensitivityPoint, StateSpace,
};
use nalgebra::{Complex, DMatrix};

type C64 = Complex<f64>;

// --- reference data (generated) ---------------------------------------------
// A1: 6x6
fn a1() -> DMatrix<f64> {
    m(
        6,
        6,
        &[
            -2.154934, -0.517733, 0.149596, -1.789897, 0.284452, -0.321696, -0.72605, -1.845208,
            -1.951474, -0.158413, -0.731285, 0.409695, 0.442442, -0.927863, -2.876913, -1.470037,
            -0.787689, 0.319414, 0.85727, 0.2288, 0.034799, -2.811192, 0.19577, -0.81569, 0.239629,
            -0.202593, 0.856018, 0.20247, -0.574919, -0.408214, 0.755945, 0.225161, 1.696556,
            -1.962054, 0.874258, -2.967396,
        ],
    )
}
// B1: 6x2
fn b1() -> DMatrix<f64> {
    m(
        6,
        2,
        &[
            -0.868647, -0.018363, -1.510559, -1.194581, -0.505542, -0.322484, -1.903679, -0.873631,
            -0.145914, -0.131928, -0.662308, -0.004089,
        ],
    )
}
// C1: 3x6
fn c1() -> DMatrix<f64> {
    m(
        3,
        6,
        &[
            -0.513374, 1.173499, -0.809135, 0.059104, -0.489595, 0.854562, -0.971549, 0.876603,
            -1.195302, -1.366997, -0.54847, 0.092127, -1.521024, -0.504189, -0.00397, -0.035558,
            0.875566, 0.784274,
        ],
    )
}
// D1: 3x2
fn d1() -> DMatrix<f64> {
    m(
        3,
        2,
        &[0.033283, 0.091343, 0.093973, -0.110916, 0.218526, -0.004893],
    )
}
// A2: 3x3
fn a2() -> DMatrix<f64> {
    m(
        3,
        3,
        &[
            -1.408775, 0.600149, -0.488577, 0.627157, -2.004232, 0.725358, -1.263874, 0.375733,
            -1.016058,
        ],
    )
}
// B2: 3x3
fn b2() -> DMatrix<f64> {
    m(
        3,
        3,
        &[
            -0.501483, 0.153073, -0.575308, -0.771943, 0.394906, 1.931207, -0.997757, 1.155167,
            1.081558,
        ],
    )
}
// C2: 2x3
fn c2() -> DMatrix<f64> {
    m(
        2,
        3,
        &[-1.12008, 0.190235, 0.524039, -0.910856, 1.079218, 0.87791],
    )
}
// D2: 2x3
fn d2() -> DMatrix<f64> {
    m(
        2,
        3,
        &[0.169844, 0.038983, 0.094603, 0.181212, 0.020299, -0.050022],
    )
}
const G1_AT_3P7: [(f64, f64); 6] = [
    (-0.04039001211649356, 0.3509530143714721),
    (0.04895812838477501, 0.28664029196013774),
    (0.6970944060573421, -0.181397263292278),
    (0.14381446736728687, 0.09231843929074623),
    (0.39021150435107027, -0.038624600306795195),
    (0.043102134419873865, 0.03370964375316148),
];
const SERIES_G2G1_AT_3P7: [(f64, f64); 4] = [
    (0.05563272754988844, -0.20630426371429525),
    (0.040270364653098197, 0.02327494053079502),
    (-0.08580510316041792, -0.575946085485561),
    (-0.008539315370375647, -0.030759549697225018),
];
const PARALLEL_AT_3P7: [(f64, f64); 4] = [
    (0.12373055229662377, 0.38464454315994656),
    (0.0981076161549751, 0.14020058654723103),
    (0.7932384816946669, 0.14463044331192987),
    (0.21159554148394333, -0.2677370978032712),
];
const FBPOS_AT_3P7: [(f64, f64); 6] = [
    (0.19154918412892655, 0.26670355362634496),
    (0.05910997777376914, 0.2974803622595094),
    (0.6722988173416645, -0.45784163963896074),
    (0.1825449074767605, 0.08320320692440325),
    (0.39135987928802485, -0.1680570928759534),
    (0.06327370198693973, 0.03381576717587451),
];
const FBNEG_AT_3P7: [(f64, f64); 6] = [
    (-0.25401858130578636, 0.33793684293313886),
    (0.05884526838554789, 0.2831718672751451),
    (0.6215431853933124, 0.02049566872645542),
    (0.11776527079871912, 0.08134371691182146),
    (0.3488472863296408, 0.0498030626150735),
    (0.029706714587238864, 0.024709423137639602),
];
const POLES_A1: [(f64, f64); 6] = [
    (-3.4334516031399223, 0.0),
    (-3.4052681841081185, -0.9104129308561346),
    (-3.4052681841081185, 0.9104129308561346),
    (-1.6872004942273346, 0.0),
    (-0.7993742750270507, 0.0),
    (-0.49999925938945056, 0.0),
];
const C1_RESP: [(f64, f64); 7] = [
    (1800.0000000000002, 0.0),
    (511.2116624010606, -809.7682178948386),
    (9.487062097893865, -112.48747791209509),
    (2.4873534802074175, -11.156418150783521),
    (2.2163323885658786, 0.25492888549253206),
    (-15.839780239251807, 20.858939216610977),
    (330.5998986614666, 517.8547816984918),
];
const TF_RESP: [(f64, f64); 4] = [
    (0.5, 0.0),
    (0.611764705882353, 0.04705882352941176),
    (0.5499999999999999, -0.35),
    (0.09320754716981132, -0.25622641509433963),
];
// X_CARE: 6x6
fn x_care() -> DMatrix<f64> {
    m(
        6,
        6,
        &[
            0.9977979586921334,
            -0.6898295552038601,
            0.671607284042792,
            -0.02100556861610072,
            0.07257258499681238,
            -0.4141421707593619,
            -0.6898295552038601,
            1.1885003929912414,
            -1.093226998501537,
            0.04926945042395206,
            -0.6992570630778725,
            0.3087013750838723,
            0.671607284042792,
            -1.093226998501537,
            1.1048627163174114,
            -0.009232455505240383,
            0.7478671561358043,
            -0.2345560199722106,
            -0.02100556861610072,
            0.04926945042395206,
            -0.009232455505240383,
            0.2785801360390421,
            0.02119296696413954,
            0.0052783904991757485,
            0.07257258499681238,
            -0.6992570630778725,
            0.7478671561358043,
            0.02119296696413954,
            0.7973796407618323,
            0.010967645826516392,
            -0.4141421707593619,
            0.3087013750838723,
            -0.2345560199722106,
            0.0052783904991757485,
            0.010967645826516392,
            0.276278487351192,
        ],
    )
}
// X_CARE_UNSTABLE_A: 6x6
fn x_care_unstable_a() -> DMatrix<f64> {
    m(
        6,
        6,
        &[
            61.77862094517779,
            -74.03187774245391,
            68.96934214443169,
            12.970585651442855,
            245.613618623653,
            -69.53191669476291,
            -74.03187774245391,
            103.51714593339877,
            -102.94565880872719,
            -18.72588568843667,
            -327.66336739736096,
            88.33307150930145,
            68.96934214443169,
            -102.94565880872719,
            139.25251318716718,
            -5.471765337699268,
            429.87055544899636,
            -78.26903991708807,
            12.970585651442855,
            -18.72588568843667,
            -5.471765337699268,
            22.500792760100815,
            -15.71215885220866,
            -21.417379442999554,
            245.613618623653,
            -327.66336739736096,
            429.87055544899636,
            -15.71215885220866,
            1471.754291603443,
            -279.93912129419175,
            -69.53191669476291,
            88.33307150930145,
            -78.26903991708807,
            -21.417379442999554,
            -279.93912129419175,
            84.05418292400202,
        ],
    )
}
// P_LYAP: 6x6
fn p_lyap() -> DMatrix<f64> {
    m(
        6,
        6,
        &[
            0.3980539586236508,
            -0.6158206895022801,
            0.4097487572581653,
            -0.10608178586061785,
            0.23913403493098256,
            0.4901754725452842,
            -0.6158206895022801,
            1.9130494787925634,
            -0.7312021952738817,
            1.005604677643413,
            -0.4052550507436054,
            -0.8189670285790118,
            0.4097487572581653,
            -0.7312021952738819,
            0.47196848101512756,
            -0.2231147537504715,
            0.22251008280270243,
            0.5183373796832407,
            -0.10608178586061773,
            1.0056046776434133,
            -0.22311475375047155,
            0.8718674067023852,
            0.0328479277319016,
            -0.14658284765670535,
            0.23913403493098273,
            -0.40525505074360524,
            0.22251008280270243,
            0.032847927731901566,
            0.36670373357376107,
            0.3553323615254845,
            0.49017547254528415,
            -0.8189670285790118,
            0.5183373796832407,
            -0.1465828476567054,
            0.3553323615254844,
            0.6346050812525603,
        ],
    )
}
// hinf of G1 by ct.linfnorm (slycot ab13dd): (np.float64(6.587443291670387), np.float64(0.0))
// hinf of G1 with D=0: (np.float64(6.585768062248921), np.float64(0.0))
// hinf resonant MIMO: (np.float64(55.908412445504), np.float64(9.998985959962885))
// hinf ZOH(G1, 0.01) discrete: (np.float64(6.5874432916713515), np.float64(0.0))
// ZOH_A: 6x6
fn zoh_a() -> DMatrix<f64> {
    m(
        6,
        6,
        &[
            0.9786197303795717,
            -0.005107903505333704,
            0.0014909730342773419,
            -0.017433331302555283,
            0.002787974488159905,
            -0.003078254041276416,
            -0.007158828982456256,
            0.981834313322537,
            -0.01906244354042267,
            -0.0013904933435617227,
            -0.007143743246395583,
            0.004001219319925301,
            0.00428864625738249,
            -0.009078666492734581,
            0.9717235501618956,
            -0.014358368888829666,
            -0.007703300600761251,
            0.0031509150362194287,
            0.00832729619953197,
            0.0022014905942666905,
            0.00026373027739583915,
            0.9722808863519946,
            0.0018925819191679323,
            -0.007936875493327673,
            0.0023829796518550525,
            -0.002048945259051012,
            0.008401712229415331,
            0.0019488243095909126,
            0.9942292312874704,
            -0.0040130645935331595,
            0.007325201060755928,
            0.002071665357349288,
            0.016495373798314172,
            -0.019242213630210413,
            0.008507894228413576,
            0.9708417133299607,
        ],
    )
}
// ZOH_B: 6x2
fn zoh_b() -> DMatrix<f64> {
    m(
        6,
        2,
        &[
            -0.008382682414102071,
            -7.83840521574272e-05,
            -0.014882128640380472,
            -0.011794083054291669,
            -0.0048003578515582075,
            -0.003056490484017596,
            -0.018800679238825897,
            -0.008630319624759264,
            -0.0014766791619753358,
            -0.0013256759066184605,
            -0.006438204109167497,
            -1.6083789725459617e-06,
        ],
    )
}
// ZOH_C: 3x6
fn zoh_c() -> DMatrix<f64> {
    m(
        3,
        6,
        &[
            -0.513374, 1.173499, -0.809135, 0.059104, -0.489595, 0.854562, -0.971549, 0.876603,
            -1.195302, -1.366997, -0.54847, 0.092127, -1.521024, -0.504189, -0.00397, -0.035558,
            0.875566, 0.784274,
        ],
    )
}
// ZOH_D: 3x2
fn zoh_d() -> DMatrix<f64> {
    m(
        3,
        2,
        &[0.033283, 0.091343, 0.093973, -0.110916, 0.218526, -0.004893],
    )
}
// TUSTIN_A: 6x6
fn tustin_a() -> DMatrix<f64> {
    m(
        6,
        6,
        &[
            0.9786198288139619,
            -0.0051080137658408575,
            0.0014911370586509155,
            -0.017436423147472492,
            0.0027883715050447486,
            -0.0030795392299651867,
            -0.007158992869231232,
            0.9818326650957121,
            -0.01906545846479998,
            -0.0013924548019765147,
            -0.007144848103979999,
            0.004001690090302557,
            0.004289726619443063,
            -0.009079843974306147,
            0.9717207146693391,
            -0.014360571264065583,
            -0.0077043486618766,
            0.0031510186155357454,
            0.008328991490030647,
            0.002202324232390397,
            0.00026486120269893205,
            0.9722792842029233,
            0.0018931726956460755,
            -0.007938387456939398,
            0.0023829127774946494,
            -0.0020486234948671115,
            0.0084026792068279,
            0.0019493659289597897,
            0.994229548487864,
            -0.0040133758731202675,
            0.0073269647279899245,
            0.0020735028739142427,
            0.01649917933736888,
            -0.019243840654498634,
            0.008509666670536393,
            0.9708386353870199,
        ],
    )
}
// TUSTIN_B: 6x2
fn tustin_b() -> DMatrix<f64> {
    m(
        6,
        2,
        &[
            -0.008384669805375307,
            -7.917299908288751e-05,
            -0.014883875860506676,
            -0.011795185733590462,
            -0.004802115531116732,
            -0.003057655855377636,
            -0.018801504154880744,
            -0.008630654196066198,
            -0.0014763106850089374,
            -0.0013254378600519538,
            -0.006438737507867595,
            -1.508201345666228e-06,
        ],
    )
}
// TUSTIN_C: 3x6
fn tustin_c() -> DMatrix<f64> {
    m(
        3,
        6,
        &[
            -0.511028527377601,
            1.1692764452123334,
            -0.8042628657900748,
            0.05905357142657323,
            -0.4862814876636406,
            0.8447134397431951,
            -0.9728734403848351,
            0.8757001822790258,
            -1.1892069632648827,
            -1.333028490868885,
            -0.5476711416294109,
            0.09867690850513994,
            -1.4991996040981224,
            -0.49582929600110787,
            0.00990218380528493,
            -0.028117831100332464,
            0.8760389709198887,
            0.7725498665299322,
        ],
    )
}
// TUSTIN_D: 3x2
fn tustin_d() -> DMatrix<f64> {
    m(
        3,
        2,
        &[
            0.025699533807282345,
            0.08574829788925947,
            0.10735148797929939,
            -0.10795752512059739,
            0.22582741845710302,
            -0.002280618270618278,
        ],
    )
}
// TUSTIN_PW_A: 6x6
fn tustin_pw_a() -> DMatrix<f64> {
    m(
        6,
        6,
        &[
            0.9784593133544094,
            -0.005146145805217971,
            0.0015023891692153989,
            -0.017564928256852123,
            0.0028090552333045753,
            -0.0031018272891360286,
            -0.007212402732846199,
            0.9816973058223506,
            -0.01920639169141345,
            -0.001401576679291423,
            -0.007197665559540558,
            0.004031259818178319,
            0.004321189598469517,
            -0.009147072643931291,
            0.9715103635381858,
            -0.01446671345888902,
            -0.007761364560653708,
            0.003174539473133666,
            0.008390207000673892,
            0.002218357591222896,
            0.00026625788313120846,
            0.9720724366501836,
            0.0019070220258256313,
            -0.007996834733418482,
            0.002400843399978135,
            -0.0020642933545207136,
            0.008465092976734978,
            0.0019635569968703115,
            0.994185722199923,
            -0.004043232405684819,
            0.007380683937115145,
            0.0020878796108656987,
            0.016620578493366064,
            -0.019386645372918034,
            0.008572333650303096,
            0.9706217764684086,
        ],
    )
}
// TUSTIN_PW_B: 6x2
fn tustin_pw_b() -> DMatrix<f64> {
    m(
        6,
        2,
        &[
            -0.008445870456175862,
            -7.899384778227177e-05,
            -0.014994868439285767,
            -0.011883329965726849,
            -0.004836567485429614,
            -0.0030795485783462894,
            -0.018942021065551148,
            -0.008695174069093755,
            -0.0014876060220074788,
            -0.0013355104025538464,
            -0.006486073255122568,
            -1.217002949953564e-06,
        ],
    )
}
// TUSTIN_PW_C: 3x6
fn tustin_pw_c() -> DMatrix<f64> {
    m(
        3,
        6,
        &[
            -0.511011019388766,
            1.1692444624267884,
            -0.8042267112369405,
            0.05905354200331886,
            -0.4862568064928999,
            0.8446399169217425,
            -0.9728819629911131,
            0.8756935576505376,
            -1.1891609625331545,
            -1.3327757182878894,
            -0.5476648242521506,
            0.09872478571917083,
            -1.49903630162545,
            -0.4957675467550868,
            0.010004476435152256,
            -0.02806370001817405,
            0.876041810273342,
            0.7724622458576874,
        ],
    )
}
// TUSTIN_PW_D: 3x2
fn tustin_pw_d() -> DMatrix<f64> {
    m(
        3,
        2,
        &[
            0.025642443368750437,
            0.0857060738689924,
            0.10745011995023698,
            -0.10793628679537283,
            0.22588100253794124,
            -0.002261638683535062,
        ],
    )
}
const HSV_G1: [f64; 6] = [
    3.76388608429816,
    0.6359153425918028,
    0.27737448556173966,
    0.05829548140987652,
    0.025017507806850848,
    0.008083133256183187,
];
const BALRED3_AT: [(f64, f64); 18] = [
    (-3.465264212662503, 0.0),
    (-2.497882373769564, 0.0),
    (-3.3002802818821735, 0.0),
    (-3.0501459473828505, 0.0),
    (2.0255792669697676, 0.0),
    (1.2805110763893128, 0.0),
    (-0.410723042508018, 1.2394444104504145),
    (-0.22967467566851274, 0.9270971120595441),
    (0.6908656948009971, 1.383920559633818),
    (-0.06365184612897096, 1.143296269152002),
    (0.05206495137699685, -0.3532995499317889),
    (-0.23283592715665377, -0.29891280989441976),
    (-0.008076152210747797, 0.27872404668169315),
    (0.07169250155217238, 0.198265998223442),
    (0.5121131701732139, -0.26384705466957886),
    (0.06664918148007078, 0.002291106072285873),
    (0.38279416857993653, -0.10979809369673602),
    (0.03780609594424934, -0.007562459802733512),
];
// balred3 hinf err: (np.float64(0.1074197113626005), np.float64(0.0))
const RGA_REF: [(f64, f64); 9] = [
    (1.1315539607594411, 0.004804387863196369),
    (-0.12480847582794635, -0.03428527402262016),
    (-0.00674548493149475, 0.029480886159423816),
    (-0.0740374718236751, 0.028176592958000384),
    (1.0620795745154339, 0.05444365349369493),
    (0.011957897308241185, -0.08262024645169529),
    (-0.057516488935766025, -0.03298098082119673),
    (0.06272890131251245, -0.020158379471074742),
    (0.9947875876232537, 0.05313936029227148),
];
// RGA number np.float64(0.7221707070203154)
// A4: 8x8
fn a4() -> DMatrix<f64> {
    m(
        8,
        8,
        &[
            -20.30282, 8.507291, 18.059374, -25.033891, -5.227606, 17.519229, -2.701478, 17.013889,
            -19.032596, 5.140979, 25.133952, -23.204576, -8.552763, 23.966536, 5.313586, 2.007828,
            6.940036, -11.700882, 12.810887, -18.307788, -17.505694, 22.41203, -1.049177,
            -21.156661, -11.236349, 6.973715, -2.107101, 3.139308, 15.061451, -9.465141, 5.913646,
            14.415982, -5.740263, -1.831059, 19.561287, -31.509645, -14.56027, 25.951018, 6.339607,
            -14.598488, -4.34304, -1.419933, 6.877835, -5.507612, 1.648806, 6.487981, 9.60689,
            -4.050111, -4.602348, 7.528876, -1.57487, -2.009158, 4.893467, -8.920966, -1.045666,
            8.168606, -17.445402, 8.497317, 10.513781, -11.965196, 2.235257, 7.970757, 6.471906,
            2.029601,
        ],
    )
}
// B4: 8x3
fn b4() -> DMatrix<f64> {
    m(
        8,
        3,
        &[
            -0.84487, 1.821685, -1.686116, -0.856448, 0.900917, -0.662844, -0.318335, 0.789582,
            0.957805, 0.490033, -0.541339, 0.628267, 0.153865, 1.179181, 0.38987, -0.795929,
            -0.125389, -1.552321, 0.629265, 0.447038, 0.01877, -1.345581, -0.388931, 0.682202,
        ],
    )
}
// C4: 2x8
fn c4() -> DMatrix<f64> {
    m(
        2,
        8,
        &[
            -0.184303, 0.120104, 1.145176, 0.633481, -1.598744, 0.366644, -0.935861, -2.224899,
            1.159973, -1.485598, -0.31554, 1.248971, 0.703018, -0.062049, -0.887862, 0.296123,
        ],
    )
}
// hinf G4 (slycot ab13dd): (np.float64(69.99437488037164), np.float64(2.000074351374758))

// ---------------------------------------------------------------------------

fn m(r: usize, c: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(r, c, v)
}

fn cm(r: usize, c: usize, v: &[(f64, f64)]) -> DMatrix<C64> {
    DMatrix::from_row_slice(
        r,
        c,
        &v.iter().map(|(a, b)| C64::new(*a, *b)).collect::<Vec<_>>(),
    )
}

fn g1() -> StateSpace {
    StateSpace::new(a1(), b1(), c1(), d1()).unwrap()
}

fn g2() -> StateSpace {
    StateSpace::new(a2(), b2(), c2(), d2()).unwrap()
}

/// Two lightly damped modes at 10 and 50 rad/s, 2x2.
fn resonant() -> StateSpace {
    StateSpace::new(
        m(
            4,
            4,
            &[
                0.0, 1.0, 0.0, 0.0, -100.0, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -2500.0,
                -1.0,
            ],
        ),
        m(4, 2, &[0.0, 0.0, 1.0, 0.5, 0.0, 0.0, 0.2, 1.0]),
        m(2, 4, &[100.0, 0.0, 30.0, 0.0, 0.0, 0.0, 2500.0, 0.0]),
        DMatrix::zeros(2, 2),
    )
    .unwrap()
}

fn g4() -> StateSpace {
    StateSpace::new(a4(), b4(), c4(), DMatrix::zeros(2, 3)).unwrap()
}

fn max_rel_diff(a: &DMatrix<C64>, b: &DMatrix<C64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    (a - b).norm() / b.norm().max(1e-300)
}

fn max_rel_diff_r(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    (a - b).norm() / b.norm().max(1e-300)
}

#[test]
fn poles_match_numpy_eigvals() {
    let p = g1().poles().unwrap();
    assert_eq!(p.len(), 6);
    for (got, (re, im)) in p.iter().zip(POLES_A1.iter()) {
        assert!(
            (got - C64::new(*re, *im)).norm() < 1e-12,
            "{got} vs {re}+{im}i"
        );
    }
    assert!(g1().is_stable().unwrap());
    let unstable = StateSpace::new(a1() * -1.0, b1(), c1(), d1()).unwrap();
    assert!(!unstable.is_stable().unwrap());
}

#[test]
fn frequency_response_matches_python_control() {
    let g = g1().freq_resp(3.7).unwrap();
    assert!(max_rel_diff(&g, &cm(3, 2, &G1_AT_3P7)) < 1e-13);
    // Discrete: G(e^{jωT}) of the ZOH model equals its z-domain evaluation.
    let gd = c2d_zoh(&g1(), 0.01).unwrap();
    let z = C64::new(0.0, 3.7 * 0.01).exp();
    let direct = gd.eval(z).unwrap();
    assert!(max_rel_diff(&gd.freq_resp(3.7).unwrap(), &direct) < 1e-14);
}

#[test]
fn lead_lag_in_hz_matches_its_transfer_function() {
    // c1 of the thesis (eq. 4.3), reference: control.tf(...)(jω).
    let c = StateSpace::lead_lag_hz(1800.0, &[12.0, 30.0, 50.0], &[0.01, 700.0, 1200.0]).unwrap();
    assert_eq!(c.nstates(), 3);
    let ws = [0.0, 0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0];
    for (w, (re, im)) in ws.iter().zip(C1_RESP.iter()) {
        let g = c.freq_resp(*w).unwrap()[(0, 0)];
        let r = C64::new(*re, *im);
        assert!((g - r).norm() / r.norm() < 1e-12, "ω = {w}: {g} vs {r}");
    }
    let tau = 2.0 * std::f64::consts::PI;
    let p = c.poles().unwrap();
    for (got, want) in p.iter().zip([-1200.0 * tau, -700.0 * tau, -0.01 * tau]) {
        assert!((got.re - want).abs() < 1e-9 * want.abs() && got.im == 0.0);
    }
    assert!((c.dc_gain().unwrap()[(0, 0)] - 1800.0).abs() < 1e-9);
    assert!(matches!(
        StateSpace::lead_lag_hz(1.0, &[1.0, 2.0], &[3.0]),
        Err(LtiError::InvalidParameter(_))
    ));
    assert!(matches!(
        StateSpace::lead_lag_hz(1.0, &[0.0], &[3.0]),
        Err(LtiError::InvalidParameter(_))
    ));
    assert!(matches!(
        StateSpace::lead_lag_hz(f64::NAN, &[], &[3.0]),
        Err(LtiError::NonFinite { .. })
    ));
}

#[test]
fn transfer_function_matches_python_control() {
    // (2s² + 3s + 1)/(s³ + 4s² + 5s + 2) at ω = 0, 0.5, 2, 7.
    let g = StateSpace::from_tf(&[2.0, 3.0, 1.0], &[1.0, 4.0, 5.0, 2.0]).unwrap();
    for (w, (re, im)) in [0.0, 0.5, 2.0, 7.0].iter().zip(TF_RESP.iter()) {
        let v = g.freq_resp(*w).unwrap()[(0, 0)];
        assert!((v - C64::new(*re, *im)).norm() < 1e-14, "ω = {w}: {v}");
    }
    assert!(StateSpace::from_tf(&[1.0, 0.0, 0.0], &[1.0, 1.0]).is_err());
}

#[test]
fn series_parallel_and_feedback_match_python_control() {
    let w = 3.7;
    let s = series(&g1(), &g2()).unwrap();
    assert_eq!((s.noutputs(), s.ninputs(), s.nstates()), (2, 2, 9));
    assert!(max_rel_diff(&s.freq_resp(w).unwrap(), &cm(2, 2, &SERIES_G2G1_AT_3P7)) < 1e-13);
    // mul is the product in formula order: G2·G1.
    assert!(
        max_rel_diff(
            &g2().mul(&g1()).unwrap().freq_resp(w).unwrap(),
            &s.freq_resp(w).unwrap()
        ) < 1e-15
    );

    let g3 = g1().select(&[0, 1], &[0, 1]).unwrap();
    let g2s = g2().select(&[0, 1], &[0, 1]).unwrap();
    let p = parallel(&g3, &g2s).unwrap();
    assert!(max_rel_diff(&p.freq_resp(w).unwrap(), &cm(2, 2, &PARALLEL_AT_3P7)) < 1e-13);

    // control.feedback(G1, G2, sign=+1) = (I − G1 G2)⁻¹ G1.
    let fp = feedback_positive(&g1(), &g2()).unwrap();
    assert!(max_rel_diff(&fp.freq_resp(w).unwrap(), &cm(3, 2, &FBPOS_AT_3P7)) < 1e-12);
    let fneg = feedback_negative(&g1(), &g2()).unwrap();
    assert!(max_rel_diff(&fneg.freq_resp(w).unwrap(), &cm(3, 2, &FBNEG_AT_3P7)) < 1e-12);
    // The two conventions really differ here.
    assert!(max_rel_diff(&fp.freq_resp(w).unwrap(), &fneg.freq_resp(w).unwrap()) > 0.1);
}

#[test]
fn block_diagonal_join_keeps_channels_apart() {
    let bd = block_diag(&[&g1(), &g2()]).unwrap();
    assert_eq!((bd.noutputs(), bd.ninputs(), bd.nstates()), (5, 5, 9));
    let r = bd.freq_resp(2.0).unwrap();
    let r1 = g1().freq_resp(2.0).unwrap();
    let r2 = g2().freq_resp(2.0).unwrap();
    assert!((r.view((0, 0), (3, 2)).into_owned() - r1).norm() < 1e-14);
    assert!((r.view((3, 2), (2, 3)).into_owned() - r2).norm() < 1e-14);
    assert_eq!(r.view((0, 2), (3, 3)).norm(), 0.0);
    assert_eq!(r.view((3, 0), (2, 2)).norm(), 0.0);
}

#[test]
fn bad_input_gives_clear_errors() {
    // series G1 (3 outputs) into G1 (2 inputs).
    let e = series(&g1(), &g1()).unwrap_err();
    assert!(matches!(e, LtiError::DimensionMismatch { .. }));
    assert!(e.to_string().contains("3 outputs"), "{e}");
    let e = StateSpace::new(a1(), b2(), c1(), d1()).unwrap_err();
    assert!(matches!(e, LtiError::DimensionMismatch { .. }), "{e}");
    let mut bad = a1();
    bad[(2, 3)] = f64::NAN;
    let e = StateSpace::new(bad, b1(), c1(), d1()).unwrap_err();
    assert!(matches!(e, LtiError::NonFinite { .. }));
    assert!(e.to_string().contains("NaN"), "{e}");
    let gd = c2d_zoh(&g1(), 0.01).unwrap();
    assert!(matches!(
        series(&g1(), &gd.select(&[0, 1], &[0, 1]).unwrap()),
        Err(LtiError::SampleTimeMismatch(_))
    ));
    assert!(feedback_positive(&g1(), &g1()).is_err());
    assert!(matches!(
        care(&a1(), &b1(), &a2(), &DMatrix::identity(2, 2)),
        Err(LtiError::DimensionMismatch { .. })
    ));
}

#[test]
fn care_matches_scipy_and_passes_its_residual_check() {
    // scipy.linalg.solve_continuous_are(A1, B1, C1ᵀC1 + 0.01 I, diag(1, 2)).
    let q = c1().transpose() * c1() + DMatrix::identity(6, 6) * 0.01;
    let r = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 2.0]));
    let s = care(&a1(), &b1(), &q, &r).unwrap();
    assert!(
        max_rel_diff_r(&s.x, &x_care()) < 1e-12,
        "{}",
        max_rel_diff_r(&s.x, &x_care())
    );
    assert!(s.residual < 1e-13, "residual {}", s.residual);
    assert!(s.closed_loop_abscissa < 0.0);
    // Unstable A (shifted by +3), still stabilisable.
    let a3 = a1() + DMatrix::identity(6, 6) * 3.0;
    let s = care(&a3, &b1(), &q, &r).unwrap();
    assert!(max_rel_diff_r(&s.x, &x_care_unstable_a()) < 1e-11);
    assert!(s.residual < 1e-13);
    let ac = &a3 - &b1() * r.clone().try_inverse().unwrap() * b1().transpose() * &s.x;
    assert!(lti::linalg::eigenvalues(&ac)
        .unwrap()
        .iter()
        .all(|z| z.re < 0.0));
}

#[test]
fn care_survives_bad_scaling() {
    // The same equation in states scaled by 1e-4 … 1e4 (x = T x̃): the
    // solution must transform as X̃ = Tᵀ X T, to the digits the scaling allows.
    let t = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
        1e-4, 1e-2, 1.0, 1e2, 1e3, 1e4,
    ]));
    let ti = t.clone().try_inverse().unwrap();
    let q = c1().transpose() * c1() + DMatrix::identity(6, 6) * 0.01;
    let r = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 2.0]));
    let at = &ti * a1() * &t;
    let bt = &ti * b1();
    let qt = t.transpose() * &q * &t;
    let s = care(&at, &bt, &qt, &r).unwrap();
    let want = t.transpose() * x_care() * &t;
    for i in 0..6 {
        for j in 0..6 {
            let scale = (want[(i, i)] * want[(j, j)]).sqrt();
            assert!(
                (s.x[(i, j)] - want[(i, j)]).abs() < 1e-9 * scale,
                "({i},{j})"
            );
        }
    }
    assert!(s.residual < 1e-12, "residual {}", s.residual);
}

#[test]
fn care_without_stabilising_solution_is_refused() {
    // Unstable mode (λ = 1) that the input cannot reach.
    let a = m(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    let e = care(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap_err();
    assert!(matches!(e, LtiError::NoStabilizingSolution(_)), "{e}");
    // Uncontrollable oscillator: Hamiltonian eigenvalues ±i on the axis.
    let a = m(2, 2, &[0.0, 1.0, -1.0, 0.0]);
    let e = care_general(&a, &DMatrix::zeros(2, 2), &DMatrix::identity(2, 2)).unwrap_err();
    assert!(matches!(e, LtiError::NoStabilizingSolution(_)), "{e}");
    assert!(e.to_string().contains("imaginary axis"), "{e}");
    // R not positive definite.
    let e = care(
        &a1(),
        &b1(),
        &DMatrix::identity(6, 6),
        &(-DMatrix::identity(2, 2)),
    )
    .unwrap_err();
    assert!(matches!(e, LtiError::InvalidParameter(_)), "{e}");
}

#[test]
fn lyapunov_and_sylvester_match_scipy() {
    // scipy.linalg.solve_continuous_lyapunov(A1, -B1 B1ᵀ).
    let p = lyapunov(&a1(), &(b1() * b1().transpose())).unwrap();
    assert!(max_rel_diff_r(&p, &p_lyap()) < 1e-12);
    let res = &a1() * &p + &p * a1().transpose() + b1() * b1().transpose();
    assert!(res.norm() < 1e-13);
    // Sylvester A1 X + X A2 = C: residual check (the solution is unique).
    let c = m(
        6,
        3,
        &(0..18).map(|i| (i as f64 * 0.37).sin()).collect::<Vec<_>>(),
    );
    let x = sylvester(&a1(), &a2(), &c).unwrap();
    assert!((&a1() * &x + &x * a2() - &c).norm() < 1e-12 * c.norm());
    // A and −B share eigenvalue 1: no unique solution.
    let e = sylvester(
        &DMatrix::identity(2, 2),
        &(-DMatrix::identity(2, 2)),
        &DMatrix::identity(2, 2),
    )
    .unwrap_err();
    assert!(matches!(e, LtiError::Singular { .. }), "{e}");
}

#[test]
fn hinf_norm_matches_slycot_ab13dd() {
    // control.linfnorm(sys, 1e-12), i.e. SLICOT AB13DD.
    let h = hinf_norm(&g1()).unwrap();
    assert!(
        (h.norm - 6.587443291670387).abs() < 1e-9 * 6.6,
        "{}",
        h.norm
    );
    let g1_d0 = StateSpace::new(a1(), b1(), c1(), DMatrix::zeros(3, 2)).unwrap();
    assert!((hinf_norm(&g1_d0).unwrap().norm - 6.585768062248921).abs() < 1e-9 * 6.6);
    let h = hinf_norm(&resonant()).unwrap();
    assert!((h.norm - 55.908412445504).abs() < 1e-8 * 55.9, "{}", h.norm);
    assert!(
        (h.peak_frequency - 9.998985959962885).abs() < 1e-4,
        "{}",
        h.peak_frequency
    );
    let h = hinf_norm(&g4()).unwrap();
    assert!(
        (h.norm - 69.99437488037164).abs() < 1e-8 * 70.0,
        "{}",
        h.norm
    );
    assert!((h.peak_frequency - 2.000074351374758).abs() < 1e-4);
    // Discrete (ZOH at 10 ms) through the bilinear map.
    let gd = c2d_zoh(&g1(), 0.01).unwrap();
    assert!((hinf_norm(&gd).unwrap().norm - 6.5874432916713515).abs() < 1e-9 * 6.6);
}

#[test]
fn hinf_norm_bounds_a_dense_frequency_sweep() {
    for sys in [resonant(), g4(), g1()] {
        let h = hinf_norm(&sys).unwrap();
        let mut sweep: f64 = 0.0;
        for k in 0..=20000 {
            let w = 10f64.powf(-2.0 + 5.0 * k as f64 / 20000.0);
            let s = lti::linalg::singular_values(&sys.freq_resp(w).unwrap()).unwrap()[0];
            sweep = sweep.max(s);
        }
        // The sweep never exceeds the norm and comes close to it.
        assert!(
            sweep <= h.norm * (1.0 + 1e-9),
            "sweep {sweep} > norm {}",
            h.norm
        );
        assert!(
            sweep >= h.norm * (1.0 - 1e-3),
            "sweep {sweep} << norm {}",
            h.norm
        );
    }
}

#[test]
fn hinf_norm_of_second_order_resonance_is_textbook() {
    // ωn²/(s² + 2ζωn s + ωn²): peak 1/(2ζ√(1−ζ²)) at ωn√(1−2ζ²).
    let (wn, z) = (40.0, 0.05);
    let g = StateSpace::from_tf(&[wn * wn], &[1.0, 2.0 * z * wn, wn * wn]).unwrap();
    let h = hinf_norm(&g).unwrap();
    let want = 1.0 / (2.0 * z * (1.0 - z * z).sqrt());
    assert!((h.norm - want).abs() < 1e-9 * want, "{} vs {want}", h.norm);
    assert!((h.peak_frequency - wn * (1.0 - 2.0 * z * z).sqrt()).abs() < 1e-3);
    let unstable = StateSpace::from_tf(&[1.0], &[1.0, -1.0]).unwrap();
    assert!(matches!(
        hinf_norm(&unstable),
        Err(LtiError::Unstable { .. })
    ));
}

#[test]
fn zoh_and_tustin_match_python_control_sample_system() {
    let ts = 0.01;
    let z = c2d_zoh(&g1(), ts).unwrap();
    assert_eq!(z.sample_time(), Some(ts));
    assert!(max_rel_diff_r(z.a(), &zoh_a()) < 1e-13);
    assert!(max_rel_diff_r(z.b(), &zoh_b()) < 1e-12);
    assert!(max_rel_diff_r(z.c(), &zoh_c()) < 1e-15);
    assert!(max_rel_diff_r(z.d(), &zoh_d()) < 1e-15);
    let t = c2d_tustin(&g1(), ts, None).unwrap();
    assert!(max_rel_diff_r(t.a(), &tustin_a()) < 1e-13);
    assert!(max_rel_diff_r(t.b(), &tustin_b()) < 1e-13);
    assert!(max_rel_diff_r(t.c(), &tustin_c()) < 1e-13);
    assert!(max_rel_diff_r(t.d(), &tustin_d()) < 1e-13);
    let tp = c2d_tustin(&g1(), ts, Some(30.0)).unwrap();
    assert!(max_rel_diff_r(tp.a(), &tustin_pw_a()) < 1e-13);
    assert!(max_rel_diff_r(tp.b(), &tustin_pw_b()) < 1e-13);
    assert!(max_rel_diff_r(tp.c(), &tustin_pw_c()) < 1e-13);
    assert!(max_rel_diff_r(tp.d(), &tustin_pw_d()) < 1e-13);
    // Pre-warping makes the discrete response exact at the chosen frequency
    // (and plain Tustin is not).
    let exact = g1().freq_resp(30.0).unwrap();
    assert!(max_rel_diff(&tp.freq_resp(30.0).unwrap(), &exact) < 1e-12);
    assert!(max_rel_diff(&t.freq_resp(30.0).unwrap(), &exact) > 1e-4);
    assert!(c2d_tustin(&g1(), ts, Some(400.0)).is_err()); // beyond Nyquist
    assert!(c2d_zoh(&z, ts).is_err());
    assert!(c2d_zoh(&g1(), -1.0).is_err());
}

#[test]
fn balanced_truncation_matches_python_control_balred() {
    // control.hsvd(G1) and control.balred(G1, 3, method="truncate") (SLICOT AB09AD).
    let hsv = hankel_singular_values(&g1()).unwrap();
    for (got, want) in hsv.iter().zip(HSV_G1.iter()) {
        assert!(
            (got - want).abs() < 1e-10 * want.max(1e-3),
            "{got} vs {want}"
        );
    }
    let bt = balanced_truncation(&g1(), 3).unwrap();
    assert_eq!(bt.reduced.nstates(), 3);
    for (k, w) in [0.0, 1.0, 5.0].iter().enumerate() {
        let want = cm(3, 2, &BALRED3_AT[6 * k..6 * k + 6]);
        assert!(
            max_rel_diff(&bt.reduced.freq_resp(*w).unwrap(), &want) < 1e-10,
            "ω = {w}"
        );
    }
    let bound: f64 = 2.0 * HSV_G1[3..].iter().sum::<f64>();
    assert!((bt.error_bound - bound).abs() < 1e-10);
    // Actual error ‖G − Gr‖∞ (slycot: 0.1074197113626005) within bound (C.5).
    let err = parallel(&g1(), &bt.reduced.neg()).unwrap();
    let e = hinf_norm(&err).unwrap().norm;
    assert!((e - 0.1074197113626005).abs() < 1e-8, "{e}");
    assert!(e <= bt.error_bound);
    // The reduced model is balanced: its gramians are diag(σ1..σ3).
    let (p, q) = gramians(&bt.reduced).unwrap();
    for i in 0..3 {
        for j in 0..3 {
            let want = if i == j { HSV_G1[i] } else { 0.0 };
            assert!((p[(i, j)] - want).abs() < 1e-9 && (q[(i, j)] - want).abs() < 1e-9);
        }
    }
    assert!(balanced_truncation(&g1(), 7).is_err());
    let unstable = StateSpace::new(a1() * -1.0, b1(), c1(), d1()).unwrap();
    assert!(matches!(
        balanced_truncation(&unstable, 2),
        Err(LtiError::Unstable { .. })
    ));
}

#[test]
fn rga_and_rga_number_match_numpy() {
    let g = cm(
        3,
        3,
        &[
            (1.0, 2.0),
            (0.5, -1.0),
            (0.2, 0.0),
            (0.0, 0.3),
            (2.0, -0.5),
            (1.0, 0.0),
            (1.0, 0.0),
            (-0.4, 0.1),
            (3.0, 1.0),
        ],
    );
    let l = rga(&g).unwrap();
    assert!(max_rel_diff(&l, &cm(3, 3, &RGA_REF)) < 1e-13);
    assert!((rga_number(&g).unwrap() - 0.7221707070203154).abs() < 1e-13);
    // Rows and columns of an RGA sum to one.
    for i in 0..3 {
        assert!((l.row(i).sum() - C64::new(1.0, 0.0)).norm() < 1e-13);
        assert!((l.column(i).sum() - C64::new(1.0, 0.0)).norm() < 1e-13);
    }
    let diag = cm(2, 2, &[(3.0, 1.0), (0.0, 0.0), (0.0, 0.0), (-2.0, 0.5)]);
    assert!(rga_number(&diag).unwrap() < 1e-15);
    assert!(matches!(
        rga(&cm(2, 1, &[(1.0, 0.0), (1.0, 0.0)])),
        Err(LtiError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        rga(&cm(2, 2, &[(1.0, 0.0), (2.0, 0.0), (2.0, 0.0), (4.0, 0.0)])),
        Err(LtiError::Singular { .. })
    ));
}

#[test]
fn iso_14839_zones_follow_the_ross_limits() {
    assert_eq!(Iso14839Zone::of_peak(2.99), Iso14839Zone::A);
    assert_eq!(Iso14839Zone::of_peak(3.0), Iso14839Zone::B);
    assert_eq!(Iso14839Zone::of_peak(4.0), Iso14839Zone::B);
    assert_eq!(Iso14839Zone::of_peak(4.01), Iso14839Zone::C);
    assert_eq!(Iso14839Zone::of_peak(50.0), Iso14839Zone::C);
}

#[test]
fn sensitivity_peak_of_a_siso_loop_is_analytic() {
    // P = 1/(s+1)², u = K y with K = −8: S = (s+1)²/((s+1)² + 8), whose
    // peak is √3 at ω = √11 (scipy.optimize on |S(jω)| agrees).
    let p = StateSpace::from_tf(&[1.0], &[1.0, 2.0, 1.0]).unwrap();
    let k = StateSpace::gain(DMatrix::from_element(1, 1, -8.0)).unwrap();
    let peaks = sensitivity_peaks(&p, &k, SensitivityPoint::Output).unwrap();
    assert_eq!(peaks.len(), 1);
    assert!(
        (peaks[0].peak - 3f64.sqrt()).abs() < 1e-9,
        "{}",
        peaks[0].peak
    );
    let f = 11f64.sqrt() / (2.0 * std::f64::consts::PI);
    assert!((peaks[0].frequency_hz - f).abs() < 1e-4 * f);
    assert!((peaks[0].peak_db - 20.0 * 3f64.sqrt().log10()).abs() < 1e-9);
    assert_eq!(peaks[0].zone, Iso14839Zone::A);
    let inp = sensitivity_peaks(&p, &k, SensitivityPoint::Input).unwrap();
    assert!((inp[0].peak - 3f64.sqrt()).abs() < 1e-9);
    // K = +8 is positive feedback on a stable plant: unstable loop, refused.
    let kbad = StateSpace::gain(DMatrix::from_element(1, 1, 8.0)).unwrap();
    assert!(matches!(
        sensitivity_peaks(&p, &kbad, SensitivityPoint::Output),
        Err(LtiError::Unstable { .. })
    ));
}
