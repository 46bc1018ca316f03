// Drives "husky" round the central hall of the office floor, for ever. Runs every 0.5 s (the
// event in office_patrol.ron). `state` is this script's own map, kept between runs.
let points = [[0.0, 12.0], [1.5, 12.0], [1.5, 0.0], [0.0, -1.0]];
let me = robots.husky;
let i = state.next ?? 0;
let target = points[i];
let dx = me.x - target[0];
let dy = me.y - target[1];
if state.sent != true || dx * dx + dy * dy < 0.4 * 0.4 {
    if state.sent == true {
        i = (i + 1) % points.len();
        state.laps = (state.laps ?? 0) + if i == 0 { 1 } else { 0 };
    }
    state.next = i;
    state.sent = true;
    goal("husky", points[i][0], points[i][1]);
}
