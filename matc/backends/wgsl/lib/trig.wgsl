// needs: classify
// atan2 and asin to about 2e-7 (Cephes' float kernels): WGSL's built-ins are
// only required to be within 4096 ULP (atan2) and are, on some drivers, far
// off, which moves environment look-ups by a fraction of a texel.  Every
// product and operation on a literal through matc_exact, as the dialect prints them.
fn matc_atan1(x: f32) -> f32       // |x| <= 1
{
    var off: f32 = 0.0;
    var y: f32 = x;
    if (x > 0.41421356) {
        y = matc_exact(x - 1.0) / matc_exact(x + 1.0);
        off = 0.7853982;
    }
    let z = matc_exact(y * y);
    var r = matc_exact(matc_exact(0.0805374449538 * z) - 0.138776856032);
    r = matc_exact(matc_exact(r * z) + 0.199777106478);
    r = matc_exact(matc_exact(r * z) - 0.333329491539);
    r = matc_exact(matc_exact(r * z) * y) + y;
    return off + r;
}

fn matc_atan2(y: f32, x: f32) -> f32
{
    let ax = abs(x);
    let ay = abs(y);
    if (ax == 0.0 && ay == 0.0) {
        return select(0.0, 3.1415927, bitcast<i32>(x) < 0) * select(1.0, -1.0, bitcast<i32>(y) < 0);
    }
    var a: f32;
    if (ay <= ax) {
        a = matc_atan1(ay / ax);
    } else {
        a = matc_exact(1.5707964 - matc_atan1(ax / ay));
    }
    if (x < 0.0) {
        a = matc_exact(3.1415927 - a);
    }
    return select(a, -a, y < 0.0 || (y == 0.0 && bitcast<i32>(y) < 0));
}

fn matc_asin(x: f32) -> f32
{
    let ax = abs(x);
    var z: f32;
    var t: f32;
    let big = ax > 0.5;
    if (big) {
        z = matc_exact(0.5 * matc_exact(1.0 - ax));
        t = sqrt(z);
    } else {
        z = matc_exact(ax * ax);
        t = ax;
    }
    var r = matc_exact(matc_exact(0.042163199048 * z) + 0.024181311049);
    r = matc_exact(matc_exact(r * z) + 0.045470025998);
    r = matc_exact(matc_exact(r * z) + 0.074953002686);
    r = matc_exact(matc_exact(r * z) + 0.16666752422);
    r = matc_exact(matc_exact(r * z) * t) + t;
    if (big) {
        r = matc_exact(1.5707964 - matc_exact(2.0 * r));
    }
    return select(r, -r, x < 0.0);
}
