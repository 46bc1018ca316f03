//! Deterministic random streams: one per (scene seed, robot index, purpose), independent of thread
//! count and of the order in which robots are processed.
//!
//! xoshiro256++ seeded through splitmix64; about 40 lines instead of a dependency whose stream
//! could change between versions and silently change every recorded run.

use bevy_ecs::component::Component;

/// What a stream is used for; each purpose of each robot gets its own independent stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum StreamPurpose {
    /// LiDAR range noise.
    Lidar = 1,
    /// Odometry drift.
    Odometry = 2,
    /// Start placement and other scene-level draws.
    Placement = 3,
    /// Exploration tie-breaking and recovery.
    Behaviour = 4,
}

/// A deterministic pseudo-random stream (xoshiro256++).
#[derive(Component, Clone, Debug, PartialEq, Eq)]
pub struct RngStream {
    state: [u64; 4],
}

/// One step of xoshiro256++ on `s`: the next 64 random bits.
#[inline(always)]
fn xoshiro_next(s: &mut [u64; 4]) -> u64 {
    let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
    let t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = s[3].rotate_left(45);
    result
}

/// One ziggurat trial from 32 bits for [`RngStream::fill_normals_f32`]: the rectangle test in
/// `f32`, the rest in [`RngStream::normal_f32_slow`] (on a stream made from `state`, which
/// gets the stream's state back).
#[inline(always)]
fn normal_f32_from(state: &mut [u64; 4], bits: u32, zig: &Ziggurat) -> f32 {
    let layer = (bits & 0xff) as usize;
    // The other 24 bits as a uniform u = i / 2^23 in [-1, 1): i is exact in f32, and so is the
    // layer's x / 2^23, so that i * (x / 2^23) rounds the same product as u * x.
    let i = ((bits >> 8) as i32 - (1 << 23)) as f32;
    let x = i * zig.x32_scaled[layer];
    if x.abs() < zig.x32[layer + 1] {
        return x; // Inside the layer's rectangle that lies wholly under the curve.
    }
    let (x, next) = normal_f32_slow_from(*state, layer, i * (1.0 / (1u32 << 23) as f32), zig);
    *state = next;
    x
}

/// [`RngStream::normal_f32_slow`] on a stream in state `state`: the sample and the new state
/// (by value, so that the caller's state need not live in memory).
#[cold]
#[inline(never)]
fn normal_f32_slow_from(state: [u64; 4], layer: usize, u: f32, zig: &Ziggurat) -> (f32, [u64; 4]) {
    let mut rng = RngStream { state };
    let x = rng.normal_f32_slow(layer, u, zig);
    (x, rng.state)
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl RngStream {
    /// A stream from a raw 64-bit seed.
    pub fn from_seed(seed: u64) -> Self {
        let mut sm = seed;
        let state = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        Self { state }
    }

    /// The stream for one purpose of one robot of a scene run with `scene_seed`.
    pub fn for_robot(scene_seed: u64, robot_index: u32, purpose: StreamPurpose) -> Self {
        let mut sm = scene_seed ^ 0x5DEE_CE66_D1CE_4E5B;
        let a = splitmix64(&mut sm);
        let mut sm2 = a ^ ((robot_index as u64) << 8) ^ (purpose as u64);
        Self::from_seed(splitmix64(&mut sm2))
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        xoshiro_next(&mut self.state)
    }

    /// Uniform in `[0, 1)`.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    #[inline]
    pub fn uniform_range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform in `(0, 1]`.
    #[inline]
    fn uniform_open_low(&mut self) -> f64 {
        1.0 - self.uniform()
    }

    /// A standard normal sample, exact, by Marsaglia and Tsang's ziggurat with 256 layers (as
    /// `rand_distr` does it): one 64-bit draw and a table look-up for about 99% of the samples,
    /// no logarithm or sine.
    #[inline]
    pub fn normal(&mut self) -> f64 {
        self.normal_from(&ZIGGURAT)
    }

    /// Fills `out` with standard normal samples in `f32`, two from each 64-bit draw: the same
    /// 256-layer ziggurat on 32 bits each (8 for the layer, 24 for the position in it), so
    /// about 99% of the samples cost half a draw, a table look-up and a compare. The rare
    /// wedge and tail samples take the exact `f64` path; the distribution is exact up to `f32`
    /// rounding. For hot loops such as a scan's range noise.
    pub fn fill_normals_f32(&mut self, out: &mut [f32]) {
        let zig: &Ziggurat = &ZIGGURAT;
        // The state as a local that stays in registers through the loop (the slow path gets
        // it by value and gives it back), written back at the end.
        let mut state = self.state;
        let mut pairs = out.chunks_exact_mut(2);
        for pair in &mut pairs {
            let bits = xoshiro_next(&mut state);
            pair[0] = normal_f32_from(&mut state, bits as u32, zig);
            pair[1] = normal_f32_from(&mut state, (bits >> 32) as u32, zig);
        }
        if let [last] = pairs.into_remainder() {
            let bits = xoshiro_next(&mut state);
            *last = normal_f32_from(&mut state, bits as u32, zig);
        }
        self.state = state;
    }

    /// The rest of a trial outside the rectangles: the tail for the base layer, else the
    /// wedge test; a rejected trial starts over (with the `f64` sampler: any exact one will do,
    /// since a rejection sampler's accepted samples do not depend on earlier trials).
    #[inline(always)]
    fn normal_f32_slow(&mut self, layer: usize, u: f32, zig: &Ziggurat) -> f32 {
        if layer == 0 {
            return self.normal_tail(u < 0.0) as f32;
        }
        let x = f64::from(u) * zig.x[layer];
        let y = zig.f[layer + 1] + (zig.f[layer] - zig.f[layer + 1]) * self.uniform();
        if y < exp(-0.5 * x * x) {
            x as f32
        } else {
            self.normal_from(zig) as f32
        }
    }

    #[inline]
    fn normal_from(&mut self, zig: &Ziggurat) -> f64 {
        loop {
            let bits = self.next_u64();
            let layer = (bits & 0xff) as usize;
            // 52 bits (independent of the layer's 8) as a uniform in [0, 1), then (-1, 1).
            let f = (bits >> 12) as f64 * (1.0 / (1u64 << 52) as f64);
            let u = 2.0 * f - 1.0;
            let x = u * zig.x[layer];
            if x.abs() < zig.x[layer + 1] {
                return x; // Inside the layer's rectangle that lies wholly under the curve.
            }
            if layer == 0 {
                return self.normal_tail(u < 0.0);
            }
            let y = zig.f[layer + 1] + (zig.f[layer] - zig.f[layer + 1]) * self.uniform();
            if y < exp(-0.5 * x * x) {
                return x;
            }
        }
    }

    /// A sample of the normal tail beyond `ZIGGURAT_R` (Marsaglia's method), negated when
    /// `negative`.
    #[cold]
    fn normal_tail(&mut self, negative: bool) -> f64 {
        loop {
            let x = ln(self.uniform_open_low()) / ZIGGURAT_R;
            let y = ln(self.uniform_open_low());
            if -2.0 * y >= x * x {
                return if negative {
                    x - ZIGGURAT_R
                } else {
                    ZIGGURAT_R - x
                };
            }
        }
    }
}

/// Where the ziggurat's base layer meets the tail (256 layers).
const ZIGGURAT_R: f64 = 3.654_152_885_361_009;

/// The area of each ziggurat layer under `exp(-x^2 / 2)` (256 layers; the tables were made
/// from it).
#[cfg(test)]
const ZIGGURAT_V: f64 = 0.004_928_673_233_99;

/// Layer edges `x[i]` (decreasing, `x[0]` the base layer's equivalent width, `x[1] = R`,
/// `x[256] = 0`) and `f[i] = exp(-x[i]^2 / 2)`.
struct Ziggurat {
    x: [f64; 257],
    f: [f64; 257],
    /// `x` rounded to `f32`, for [`RngStream::fill_normals_f32`].
    x32: [f32; 257],
    /// `x32 / 2^23` (exact: a power of two), which takes a 24-bit integer to `u * x32`.
    x32_scaled: [f32; 257],
}

/// The tables. `x` and `f` are constants (below), not computed at start-up: `ln` and `exp`
/// may round differently in another libm build or on another CPU (glibc picks FMA variants at
/// run time), and one layer edge an ulp apart would change every run's noise. `x32` and
/// `x32_scaled` follow from them by correctly rounded operations only.
static ZIGGURAT: Ziggurat = Ziggurat {
    x: ZIGGURAT_X,
    f: ZIGGURAT_F,
    x32: f64_table_to_f32(&ZIGGURAT_X, 1.0),
    x32_scaled: f64_table_to_f32(&ZIGGURAT_X, 1.0 / (1u32 << 23) as f32),
};

/// `table` rounded to `f32`, each times `scale` (a power of two, so exact).
const fn f64_table_to_f32(table: &[f64; 257], scale: f32) -> [f32; 257] {
    let mut out = [0.0f32; 257];
    let mut i = 0;
    while i < 257 {
        out[i] = table[i] as f32 * scale;
        i += 1;
    }
    out
}

/// `exp` and `ln` of the samplers' wedge and tail tests, from the `libm` crate (a Rust port of
/// musl's): the same bits on every machine, unlike the platform's libm.
fn exp(x: f64) -> f64 {
    libm::exp(x)
}

fn ln(x: f64) -> f64 {
    libm::log(x)
}

// The ziggurat's layer edges and their densities for 256 layers, printed (shortest
// round-trip form) from the layer recurrence x[i] = sqrt(-2 ln(V / x[i-1] + f(x[i-1]))) with
// x[0] = V / f(R), x[1] = R; `the_constant_tables_solve_the_layer_recurrence` checks them.
const ZIGGURAT_X: [f64; 257] = [
    3.91075795953709,
    3.654152885361009,
    3.4492782985609645,
    3.320244733839166,
    3.224575052047029,
    3.14788928951715,
    3.083526132001233,
    3.0278377917686354,
    2.978603279880845,
    2.9343668672078542,
    2.894121053612348,
    2.8571387308721325,
    2.822877396825325,
    2.7909211740007858,
    2.7609440052788226,
    2.732685359042827,
    2.705933656121858,
    2.680514643284522,
    2.6562830375755024,
    2.6331163936303246,
    2.6109105184875485,
    2.589575986706995,
    2.5690354526805366,
    2.5492215503234608,
    2.530075232158517,
    2.5115444416253423,
    2.4935830412696807,
    2.4761499396691433,
    2.4592083743333113,
    2.4427253181989568,
    2.426670984935726,
    2.4110184138996855,
    2.3957431197804806,
    2.380822795170626,
    2.3662370567158186,
    2.35196722737766,
    2.3379961487950314,
    2.324308018869623,
    2.31088825059985,
    2.2977233489013296,
    2.284800802722946,
    2.272108990226824,
    2.259637095172218,
    2.2473750329458078,
    2.235313384928328,
    2.2234433400909057,
    2.2117566428825444,
    2.200245546609648,
    2.1889027716247207,
    2.1777214677386416,
    2.166695180352646,
    2.1558178198750633,
    2.1450836340462036,
    2.13448718284432,
    2.1240233156878157,
    2.113687150684934,
    2.103474055713147,
    2.0933796311370503,
    2.083399693996552,
    2.0735302635169788,
    2.0637675478099564,
    2.054107931648865,
    2.044547965215733,
    2.0350843537278087,
    2.025713947862033,
    2.0164337349043717,
    2.007240830558685,
    1.9981324713565642,
    1.9891060076155713,
    1.9801588968985984,
    1.9712886979317696,
    1.962493064942462,
    1.953769742382734,
    1.945116560006754,
    1.936531428273759,
    1.9280123340507183,
    1.9195573365912288,
    1.9111645637692822,
    1.9028322085484464,
    1.89455852566871,
    1.8863418285347764,
    1.8781804862909777,
    1.8700729210692368,
    1.8620176053976323,
    1.8540130597581481,
    1.8460578502831198,
    1.8381505865807286,
    1.8302899196806666,
    1.8224745400917832,
    1.8147031759641676,
    1.8069745913486934,
    1.7992875845475802,
    1.79164098655001,
    1.7840336595472763,
    1.776464495522345,
    1.768932414909078,
    1.7614363653167067,
    1.753975320315455,
    1.746548278279493,
    1.739154261283669,
    1.7317923140507072,
    1.7244615029457757,
    1.7171609150155407,
    1.709889657069006,
    1.702646854797614,
    1.6954316519322385,
    1.6882432094348587,
    1.6810807047228233,
    1.6739433309237604,
    1.6668302961592867,
    1.6597408228557895,
    1.6526741470806485,
    1.6456295179023603,
    1.6386061967731111,
    1.631603456932422,
    1.6246205828305684,
    1.6176568695705342,
    1.6107116223673337,
    1.603784156023583,
    1.5968737944202613,
    1.5899798700216485,
    1.5831017233934714,
    1.5762387027333329,
    1.5693901634125345,
    1.5625554675284397,
    1.555733983466555,
    1.5489250854715355,
    1.5421281532263476,
    1.5353425714388431,
    1.5285677294350246,
    1.521803020758293,
    1.5150478427739924,
    1.508301596278572,
    1.5015636851127065,
    1.4948335157777184,
    1.4881104970546544,
    1.4813940396253757,
    1.4746835556950255,
    1.467978458615231,
    1.4612781625074078,
    1.4545820818855233,
    1.4478896312776697,
    1.441200224845798,
    1.4345132760029464,
    1.4278281970272904,
    1.4211443986723231,
    1.4144612897724647,
    1.4077782768433715,
    1.4010947636762026,
    1.3944101509250713,
    1.3877238356868846,
    1.381035211072742,
    1.3743436657700305,
    1.367648583594318,
    1.3609493430301018,
    1.3542453167594306,
    1.3475358711773593,
    1.3408203658931521,
    1.3340981532160836,
    1.3273685776246247,
    1.32063097521773,
    1.313884673146869,
    1.3071289890273539,
    1.3003632303274337,
    1.2935866937335176,
    1.2867986644897864,
    1.2799984157103332,
    1.2731852076618437,
    1.2663582870146883,
    1.2595168860601442,
    1.2526602218912979,
    1.245787495544998,
    1.2388978911020274,
    1.231990574742445,
    1.225064693752808,
    1.2181193754817266,
    1.2111537262399112,
    1.2041668301405601,
    1.197157747875586,
    1.1901255154228016,
    1.1830691426787607,
    1.1759876120114898,
    1.1688798767268338,
    1.1617448594415742,
    1.1545814503558518,
    1.1473885054167339,
    1.1401648443639958,
    1.132909248648337,
    1.1256204592112944,
    1.118297174115063,
    1.1109380460092495,
    1.1035416794202682,
    1.0961066278476035,
    1.0886313906495142,
    1.0811144096988894,
    1.0735540657878717,
    1.0659486747575067,
    1.0582964833260065,
    1.0505956645862071,
    1.0428443131393705,
    1.0350404398286053,
    1.0271819660307513,
    1.0192667174605292,
    1.0112924174349784,
    1.0032566795395914,
    0.9951569996299431,
    0.9869907470938463,
    0.9787551552889378,
    0.9704473110588646,
    0.9620641432176052,
    0.9536024098755727,
    0.9450586844625711,
    0.9364293402808969,
    0.9277105333962348,
    0.918898183643735,
    0.909987953490769,
    0.9009752244551745,
    0.8918550707267924,
    0.8826222295789101,
    0.8732710680824946,
    0.8637955455468269,
    0.8541891710015606,
    0.8444449549024237,
    0.8345553540795188,
    0.8245122087452886,
    0.8143066701280643,
    0.8039291169826649,
    0.7933690588331528,
    0.7826150232995888,
    0.7716544242167394,
    0.7604734064220832,
    0.7490566620095817,
    0.7373872114258386,
    0.7254461409013035,
    0.7132122851820227,
    0.7006618410975844,
    0.6877678927862577,
    0.6744998228274365,
    0.660822574234206,
    0.6466957148843889,
    0.6320722363750246,
    0.6168969899962355,
    0.6011046177439404,
    0.5846167660937223,
    0.567338257040473,
    0.5491517023130268,
    0.5299097206464951,
    0.5094233295859334,
    0.48744396612175434,
    0.46363433677176324,
    0.43751840218666266,
    0.40838913458800075,
    0.3751213328504657,
    0.33573751918045946,
    0.2861745917472605,
    0.2152418959132738,
    0.0,
];
const ZIGGURAT_F: [f64; 257] = [
    0.0004774677645866553,
    0.001260285930498598,
    0.002609072746106363,
    0.0040379725933718715,
    0.005522403299264754,
    0.00705087547139211,
    0.008616582769422917,
    0.0102149714397311,
    0.011842757857943104,
    0.013497450601780807,
    0.015177088307982072,
    0.01688008315259584,
    0.01860512127578335,
    0.020351096230109354,
    0.022117062707379922,
    0.023902203305873237,
    0.025705804008632656,
    0.027527235669693315,
    0.02936593975823011,
    0.03122141719202369,
    0.0330932194586887,
    0.03498094146183307,
    0.03688421568869115,
    0.03880270740465692,
    0.04073611065607875,
    0.04268414491661938,
    0.044646552251446536,
    0.046623094902089664,
    0.048613553216035145,
    0.05061772386112179,
    0.05263541827697365,
    0.054666461325077916,
    0.05671069010639947,
    0.058767952921137984,
    0.060838108349751806,
    0.06292102443797785,
    0.06501657797147044,
    0.06712465382802399,
    0.06924514439725027,
    0.07137794905914197,
    0.07352297371424099,
    0.07568013035919496,
    0.07784933670237221,
    0.08003051581494751,
    0.08222359581349568,
    0.08442850957065466,
    0.08664519445086778,
    0.08887359206859423,
    0.09111364806670073,
    0.09336531191302662,
    0.09562853671335333,
    0.09790327903921563,
    0.10018949876917202,
    0.10248715894230627,
    0.10479622562286706,
    0.10711666777507288,
    0.10944845714721002,
    0.11179156816424558,
    0.11414597782825521,
    0.11651166562603701,
    0.1188886134433457,
    0.12127680548523544,
    0.1236762282020514,
    0.12608687022065035,
    0.12850872228047364,
    0.13094177717412817,
    0.13338602969216284,
    0.13584147657175735,
    0.13830811644906432,
    0.1407859498149683,
    0.14327497897404712,
    0.14577520800653793,
    0.14828664273312872,
    0.15080929068241017,
    0.15334316106083767,
    0.15588826472506456,
    0.15844461415652022,
    0.16101222343811766,
    0.16359110823298295,
    0.16618128576511007,
    0.16878277480185033,
    0.17139559563815562,
    0.17401977008249936,
    0.17665532144440665,
    0.1793022745235304,
    0.1819606556002165,
    0.18463049242750454,
    0.18731181422451693,
    0.19000465167119307,
    0.1927090369043288,
    0.1954250035148856,
    0.1981525865465381,
    0.20089182249543133,
    0.2036427493111215,
    0.20640540639867933,
    0.20917983462193565,
    0.21196607630785294,
    0.2147641752520085,
    0.21757417672517837,
    0.2203961274810116,
    0.2232300757647896,
    0.22607607132326488,
    0.22893416541557748,
    0.23180441082524852,
    0.2346868618732527,
    0.23758157443217368,
    0.2404886059414491,
    0.243408015423712,
    0.24633986350223877,
    0.2492842124195167,
    0.25224112605694377,
    0.25521066995567715,
    0.258192911338648,
    0.2611879191337637,
    0.26419576399831757,
    0.26721651834463184,
    0.27025025636696,
    0.2732970540696758,
    0.27635698929678126,
    0.2794301417627653,
    0.2825165930848494,
    0.2856164268166581,
    0.28872972848335393,
    0.291856585618281,
    0.29499708780116257,
    0.29815132669790134,
    0.3013193961020341,
    0.3045013919778963,
    0.30769741250555377,
    0.3109075581275637,
    0.31413193159763014,
    0.3173706380312224,
    0.32062378495823013,
    0.323891482377732,
    0.3271738428149586,
    0.3304709813805371,
    0.3337830158321085,
    0.3371100666384128,
    0.34045225704594545,
    0.34380971314829134,
    0.3471825639582515,
    0.3505709414828812,
    0.35397498080156925,
    0.3573948201472905,
    0.36083060099117575,
    0.3642824681305496,
    0.3677505697805962,
    0.37123505766982134,
    0.3747360871394914,
    0.3782538172472381,
    0.38178841087503135,
    0.38534003484173396,
    0.3889088600204646,
    0.39249506146101076,
    0.3960988185175471,
    0.39972031498193167,
    0.4033597392228689,
    0.40701728433124795,
    0.4106931482719832,
    0.4143875340427068,
    0.4181006498396846,
    0.4218327092313533,
    0.4255839313399006,
    0.4293545410313415,
    0.43314476911457406,
    0.4369548525499293,
    0.4407850346677699,
    0.44463556539772775,
    0.44850670150921407,
    0.4523987068638825,
    0.45631185268077357,
    0.4602464178149235,
    0.46420268905027884,
    0.46818096140782217,
    0.47218153846988326,
    0.4762047327216838,
    0.4802508659112497,
    0.4843202694289116,
    0.48841328470771206,
    0.49253026364614866,
    0.4966715690547963,
    0.5008375751284821,
    0.5050286679458288,
    0.5092452459981361,
    0.513487720749743,
    0.5177565172322006,
    0.5220520746747949,
    0.5263748471741867,
    0.5307253044061939,
    0.5351039323830196,
    0.5395112342595446,
    0.5439477311926499,
    0.5484139632579211,
    0.5529104904285199,
    0.5574378936214863,
    0.5619967758172779,
    0.5665877632589518,
    0.571211506738075,
    0.5758686829752105,
    0.5805599961036835,
    0.5852861792663003,
    0.590047996335792,
    0.5948462437709913,
    0.5996817526221677,
    0.6045553907005495,
    0.6094680649288954,
    0.6144207238920768,
    0.6194143606090392,
    0.6244500155502742,
    0.6295287799281283,
    0.63465179929096,
    0.639820277456439,
    0.6450354808242519,
    0.6502987431142946,
    0.6556114705832247,
    0.6609751477802414,
    0.6663913439123806,
    0.6718617199007664,
    0.6773880362225131,
    0.6829721616487914,
    0.6886160830085271,
    0.6943219161300326,
    0.7000919181404901,
    0.7059285013367974,
    0.7118342488823585,
    0.7178119326349014,
    0.7238645334728816,
    0.7299952645658024,
    0.7362075981312667,
    0.7425052963446362,
    0.7488924472237267,
    0.7553735065117545,
    0.7619533468415465,
    0.7686373158033348,
    0.7754313049861383,
    0.7823418326598619,
    0.7893761435711986,
    0.7965423304282546,
    0.8038494831763895,
    0.8113078743182199,
    0.8189291916094148,
    0.8267268339520942,
    0.8347162929929304,
    0.8429156531184411,
    0.8513462584651237,
    0.8600336212030086,
    0.8690086880437932,
    0.8783096558161468,
    0.8879846607633999,
    0.898095921906304,
    0.9087264400605629,
    0.9199915050483602,
    0.9320600759689902,
    0.945198953453078,
    0.9598790918124159,
    0.9771017012827313,
    1.0,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_constant_tables_solve_the_layer_recurrence() {
        // Recomputed here with libm's exp and ln: equal to the constants within a few ulps
        // (an exact match is not expected of another libm: that is why they are constants).
        let pdf = |x: f64| exp(-0.5 * x * x);
        let mut x = [0.0; 257];
        x[0] = ZIGGURAT_V / pdf(ZIGGURAT_R);
        x[1] = ZIGGURAT_R;
        for i in 2..256 {
            x[i] = (-2.0 * ln(ZIGGURAT_V / x[i - 1] + pdf(x[i - 1]))).sqrt();
        }
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-13 * b.abs().max(1e-300);
        for i in 0..256 {
            assert!(
                close(ZIGGURAT_X[i], x[i]),
                "x[{i}]: {} vs {}",
                ZIGGURAT_X[i],
                x[i]
            );
            assert!(close(ZIGGURAT_F[i], pdf(x[i])), "f[{i}]");
        }
        assert_eq!(ZIGGURAT_X[256], 0.0);
        assert_eq!(ZIGGURAT_F[256], 1.0);
        // Decreasing edges, increasing densities, each layer of area V.
        for i in 1..257 {
            assert!(ZIGGURAT_X[i] < ZIGGURAT_X[i - 1] && ZIGGURAT_F[i] > ZIGGURAT_F[i - 1]);
        }
        for i in 1..255 {
            let area = ZIGGURAT_X[i] * (ZIGGURAT_F[i + 1] - ZIGGURAT_F[i]);
            assert!((area - ZIGGURAT_V).abs() < 1e-9, "layer {i} area {area}");
        }
    }

    /// FNV-1a over the bits of `values`.
    fn checksum(values: impl Iterator<Item = u64>) -> u64 {
        values.fold(0xcbf2_9ce4_8422_2325, |h, v| {
            v.to_le_bytes()
                .iter()
                .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
        })
    }

    #[test]
    fn the_noise_streams_match_their_recorded_checksums() {
        // A million samples of each sampler, through the rectangle, wedge and tail paths (the
        // counts are checked, so the checksum covers all three). A change here changes every
        // run's noise: on another machine it means the noise is not portable; after a
        // deliberate change of the samplers, record the new sums.
        let mut rng = RngStream::for_robot(42, 3, StreamPurpose::Lidar);
        let exact: Vec<f64> = (0..1_000_000).map(|_| rng.normal()).collect();
        let tails = exact.iter().filter(|x| x.abs() > ZIGGURAT_R).count();
        assert!(tails > 100, "{tails} tail samples");
        let mut rng = RngStream::for_robot(42, 3, StreamPurpose::Lidar);
        let mut fast = vec![0.0f32; 1_000_001];
        rng.fill_normals_f32(&mut fast);
        let fast_tails = fast
            .iter()
            .filter(|x| f64::from(x.abs()) > ZIGGURAT_R)
            .count();
        assert!(fast_tails > 100, "{fast_tails} tail samples");
        let sums = (
            checksum(exact.iter().map(|x| x.to_bits())),
            checksum(fast.iter().map(|x| u64::from(x.to_bits()))),
            rng.next_u64(),
        );
        assert_eq!(
            sums,
            (
                13018118948166454456,
                1545964733056104331,
                16515074597968899991
            ),
            "recorded checksums"
        );
    }

    #[test]
    fn scaled_layers_give_the_products_of_the_uniform_bit_for_bit() {
        // The fast path's i * (x / 2^23) against u * x with u = b / 2^23 - 1 as a float, for
        // every layer: all 2^24 positions in four layers, a spread of positions in the rest.
        let zig: &Ziggurat = &ZIGGURAT;
        let check = |layer: usize, b: u32| {
            let u = b as f32 * (2.0 / (1u32 << 24) as f32) - 1.0;
            let i = (b as i32 - (1 << 23)) as f32;
            assert_eq!(
                (u * zig.x32[layer]).to_bits(),
                (i * zig.x32_scaled[layer]).to_bits(),
                "layer {layer}, position {b}"
            );
            assert_eq!(u.to_bits(), (i * (1.0 / (1u32 << 23) as f32)).to_bits());
        };
        for layer in [0, 1, 128, 255] {
            (0..1u32 << 24).for_each(|b| check(layer, b));
        }
        for layer in 0..256 {
            (0..1u32 << 24).step_by(4099).for_each(|b| check(layer, b));
            check(layer, (1 << 24) - 1);
        }
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = RngStream::for_robot(7, 0, StreamPurpose::Lidar);
        let mut b = RngStream::for_robot(7, 0, StreamPurpose::Lidar);
        let mut c = RngStream::for_robot(7, 1, StreamPurpose::Lidar);
        let mut d = RngStream::for_robot(7, 0, StreamPurpose::Odometry);
        let xa: Vec<u64> = (0..8).map(|_| a.next_u64()).collect();
        let xb: Vec<u64> = (0..8).map(|_| b.next_u64()).collect();
        let xc: Vec<u64> = (0..8).map(|_| c.next_u64()).collect();
        let xd: Vec<u64> = (0..8).map(|_| d.next_u64()).collect();
        assert_eq!(xa, xb, "same seed, same stream");
        assert_ne!(xa, xc, "robots get distinct streams");
        assert_ne!(xa, xd, "purposes get distinct streams");
    }

    /// Checks the mean, variance, the CDF at a few points and the tail beyond the base layer.
    fn assert_standard_normal(samples: &[f64]) {
        let n = samples.len() as f64;
        let mean = samples.iter().sum::<f64>() / n;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        // The shape, not just two moments: the fraction below a few points of the CDF, and the
        // tail beyond the ziggurat's base layer.
        for (z, cdf) in [
            (-3.0, 0.001_35),
            (-1.5, 0.066_81),
            (-0.5, 0.308_54),
            (0.0, 0.5),
            (1.0, 0.841_34),
            (2.0, 0.977_25),
            (2.8, 0.997_44),
        ] {
            let below = samples.iter().filter(|x| **x < z).count() as f64 / n;
            assert!(
                (below - cdf).abs() < 4.0 * (cdf * (1.0 - cdf) / n).sqrt() + 1e-4,
                "P(x < {z}) = {below}, expected {cdf}"
            );
        }
        let tail = samples.iter().filter(|x| x.abs() > ZIGGURAT_R).count() as f64 / n;
        assert!((tail - 2.58e-4).abs() < 1.5e-4, "tail beyond R: {tail}");
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut r = RngStream::from_seed(1);
        let samples: Vec<f64> = (0..200_000).map(|_| r.normal()).collect();
        assert_standard_normal(&samples);
    }

    #[test]
    fn f32_normals_are_standard_normal() {
        let mut r = RngStream::from_seed(2);
        // An odd length, so that the last sample comes from a draw of its own.
        let mut out = vec![0.0f32; 200_001];
        r.fill_normals_f32(&mut out);
        let samples: Vec<f64> = out.iter().map(|&x| f64::from(x)).collect();
        assert_standard_normal(&samples);
        // Consecutive samples, the two halves of one draw among them, are uncorrelated.
        let lag1 = samples.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / samples.len() as f64;
        assert!(lag1.abs() < 0.01, "lag-1 correlation {lag1}");
    }

    #[test]
    fn f32_normals_are_reproducible_in_any_batching() {
        let mut a = RngStream::from_seed(9);
        let mut b = a.clone();
        let mut whole = vec![0.0f32; 1000];
        a.fill_normals_f32(&mut whole);
        let mut parts = vec![0.0f32; 1000];
        let (first, second) = parts.split_at_mut(400);
        b.fill_normals_f32(first);
        b.fill_normals_f32(second);
        assert_eq!(
            whole, parts,
            "pairs come from one draw, so even batches agree"
        );
        assert_eq!(a, b, "both streams advanced alike");
    }

    #[test]
    fn ziggurat_layers_close_at_zero() {
        let zig = &ZIGGURAT;
        // The recurrence ends near 0 at layer 255 when R and V belong together.
        let top_area = zig.x[255] * (1.0 - zig.f[255]);
        assert!(
            (top_area - ZIGGURAT_V).abs() < 1e-6 * ZIGGURAT_V + 1e-9,
            "top layer area {top_area} vs {ZIGGURAT_V}"
        );
        assert!(zig.x.windows(2).all(|w| w[0] > w[1]), "edges decrease");
    }
}
